"""Requests carrying extreme finite numbers, built from the README's example (shared by the
property test, tests/reliability/test_extreme_values.py, and bench/extreme.py).

One generator, two drivers: `build(pick)` makes a request from a `Pick` (which chooses
among options and integers); `requests()` is its hypothesis strategy (shrinkable draws),
`random_request(rng)` the same with a seeded `random.Random` (the benchmark's thousands).
"""

from __future__ import annotations

import copy
import math
import random
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol, TypeVar

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: bench/ imports us too
from support.problems import README_EXAMPLE as README_EXAMPLE

T = TypeVar("T")

MAX = 1.7976931348623157e308
EXTREMES = (
    0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, -1e-300, 1e-160, 1e-12,
    1e-6, 0.5, 1.0, -1.0, 999999.9999999999, 1e6, -1e6, 1000000.0000000001, 1e7, 1e12, 1e20,
    1e50, -1e50, 1e155, 1e160, 1e300, 1e308, -1e308, MAX, -MAX,
)  # fmt: skip
"""Magnitudes at the edges of double precision and of the wire's bounds (1e6, 1e-6)."""

FACTORS = (1e-300, 1e-160, 1e-20, 1e-9, 1e-5, 3e-3, 1.0, 7e2, 1e5, 4e5, 1e6, 1e20, 1e160)
"""Whole-problem rescalings: mixed and extreme scales."""

NUMERIC_PATHS: tuple[tuple[str | int, ...], ...] = (
    ("demonstrations", 0, "points", 0, 0),
    ("demonstrations", 0, "points", 2, 0),
    ("demonstrations", 0, "points", 2, 1),
    ("demonstrations", 0, "points", 4, 1),
    ("demonstrations", 0, "weight"),
    ("stretch",),
    ("bend",),
    ("obstacle_confidence",),
    ("constraints", 0, "center", 0),
    ("constraints", 1, "center", 0),
    ("constraints", 1, "center", 1),
    ("constraints", 1, "radius"),
    ("constraints", 1, "perturbation"),
    ("constraints", 2, "center", 1),
    ("obstacles", 0, "center", 0),
    ("obstacles", 0, "center", 1),
    ("obstacles", 0, "radius"),
)


class Pick(Protocol):
    """Where the generator's choices come from."""

    def one(self, options: Sequence[T]) -> T:
        """One of `options`."""
        ...

    def integer(self, lo: int, hi: int) -> int:
        """An integer in lo..hi."""
        ...


def _set(body: dict[str, Any], path: Sequence[str | int], value: Any) -> None:
    target: Any = body
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value


def _extreme(pick: Pick) -> float:
    """An extreme value, or a random one of any magnitude (mantissa, decimal exponent)."""
    if pick.integer(0, 3):
        return pick.one(EXTREMES)
    mantissa = pick.integer(-9999, 9999) / 1000.0
    value = float(f"{mantissa}e{pick.integer(-330, 308)}")
    return value if math.isfinite(value) else MAX


def _rescaled(body: dict[str, Any], k: float, s: float) -> None:
    """Every length times k, every weight of the objective times s (no bounds kept)."""
    for demo in body["demonstrations"]:
        demo["points"] = [[k * x for x in row] for row in demo["points"]]
        demo["weight"] = s * demo.get("weight", 1.0)
    for c in body["constraints"]:
        c["center"] = [k * x for x in c["center"]]
        c["radius"] = k * c.get("radius", 0.0)
    for o in body.get("obstacles", []):
        if o["kind"] == "sphere":
            o["center"] = [k * x for x in o["center"]]
            o["radius"] *= k
        else:
            o["min"] = [k * x for x in o["min"]]
            o["max"] = [k * x for x in o["max"]]
    body["stretch"] *= s
    body["bend"] *= s


def _degenerate(body: dict[str, Any], pick: Pick) -> None:
    """Geometry at its degenerate edges."""
    pts = body["demonstrations"][0]["points"]
    kind = pick.integer(0, 9)
    if kind == 0:  # every sample one point
        body["demonstrations"][0]["points"] = [list(pts[0]) for _ in pts]
    elif kind == 1:  # two samples only, a straight line
        body["demonstrations"][0]["points"] = [pts[0], pts[-1]]
    elif kind == 2:  # collinear samples with repeats
        body["demonstrations"][0]["points"] = [[x, 0.0] for x in (0.0, 0.5, 0.5, 1.0, 2.0)]
    elif kind == 3:  # a zero-radius sphere on the path
        body["obstacles"] = [{"kind": "sphere", "center": [1.0, 0.45], "radius": 0.0}]
    elif kind == 4:  # a flat box (min = max in one dimension)
        body["obstacles"] = [{"kind": "box", "min": [1.2, -1.0], "max": [1.2, -0.5]}]
    elif kind == 5:  # a via point at the obstacle's centre
        body["constraints"][1]["center"] = list(body["obstacles"][0]["center"])
    elif kind == 6:  # constraints on one dimension, both norms, pinned
        body["constraints"][1].update(dims=[1], norm="linf", radius=0.0)
        body["constraints"][0].update(dims=[0, 1], norm="l1", radius=0.0)
    elif kind == 7:  # times with tiny, huge and uneven steps
        body["demonstrations"][0]["times"] = pick.one(
            [[0.0, 1e-300, 2e-300, 3e-300, 4e-300], [0.0, 1.0, 1.0 + 2**-40, 3.0, 1e12],
             [-1e12, -1.0, 0.0, 1.0, 1e12], [0.0, 1.0, 1.0, 2.0, 3.0]]
        )  # fmt: skip
    elif kind == 8:  # a tiny sphere in a huge problem
        body["obstacles"] = [{"kind": "sphere", "center": [1e-300, 1e6], "radius": 1e-300}]
    else:  # nearest association on repeated points
        body["association"] = "nearest"
        body["demonstrations"].append({"points": [list(p) for p in pts[::-1]]})


def build_problem(pick: Pick) -> dict[str, Any]:
    """A problem: the README's example with extreme values, rescaled or degenerate."""
    body = copy.deepcopy(README_EXAMPLE)
    kind = pick.integer(0, 4)
    if kind <= 1:  # one to three fields at extremes
        for _ in range(pick.integer(1, 3)):
            _set(body, pick.one(NUMERIC_PATHS), _extreme(pick))
    elif kind == 2:  # the whole problem in other units
        _rescaled(body, pick.one(FACTORS), pick.one((1e-7, 1e-3, 1.0, 1e3, 1e7)))
        body["normalize"] = bool(pick.integer(0, 1))
    elif kind == 3:
        _degenerate(body, pick)
    else:  # the sphere: centre far out, radius far out
        c = pick.one((1e6, 1e50, 1e160, 1e308, MAX))
        body["obstacles"] = [{"kind": "sphere", "center": [c, 0.0], "radius": c * 1e-5}]
        if pick.integer(0, 1):
            body["constraints"][1]["center"] = [c, c]
    return body


def build(pick: Pick, *, problems_only: bool = False) -> tuple[str, Any]:
    """(path, body) of one request: reproduce, sensitivity or family of a built problem."""
    problem = build_problem(pick)
    op = 0 if problems_only else pick.integer(0, 3)
    if op <= 1:
        return "/v1/reproduce", problem
    if op == 2:
        request: dict[str, Any] = {
            "problem": problem,
            "constraint": pick.one(("via", "start", "goal")),
            "samples": pick.one((2, 5)),
        }
        if pick.integer(0, 1):
            request["u_min"] = pick.one((-0.02, 0.0, 1e-300, 1e6, -MAX))
        if pick.integer(0, 1):
            request["u_max"] = pick.one(("auto", 1e-300, 0.5, 1e6, 1e7, MAX))
        return "/v1/sensitivity", request
    return "/v1/family", {"problem": problem, "levels": [0.0, pick.one((0.5, 1e-300, 1.0))]}


class _RandomPick:
    def __init__(self, rng: random.Random) -> None:
        self.rng = rng

    def one(self, options: Sequence[T]) -> T:
        return options[self.rng.randrange(len(options))]

    def integer(self, lo: int, hi: int) -> int:
        return self.rng.randint(lo, hi)


def random_request(rng: random.Random) -> tuple[str, Any]:
    """One request from a seeded generator (the benchmark)."""
    return build(_RandomPick(rng))


def requests(*, problems_only: bool = False):
    """The hypothesis strategy of `build`."""
    from hypothesis import strategies as st

    @st.composite
    def strategy(draw) -> tuple[str, Any]:
        class _DrawPick:
            def one(self, options: Sequence[T]) -> T:
                return draw(st.sampled_from(options))

            def integer(self, lo: int, hi: int) -> int:
                return draw(st.integers(lo, hi))

        return build(_DrawPick(), problems_only=problems_only)

    return strategy()
