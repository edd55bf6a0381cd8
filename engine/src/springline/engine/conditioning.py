"""The `ill-conditioned` refusal: a problem within the wire's ranges that the solver cannot
certify in double precision, refused with the inputs that make it so.

Every answer the engine gives passes the KKT certificate; when no solver meets it (or the
arithmetic overflows, or a factorization breaks down) on a problem already brought to unit
size (`scaling`), what is left is the problem's own conditioning: weights of the objective
many orders of magnitude apart, or constraints and obstacles far beyond the
demonstrations' extent. The refusal names the larger of the two.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from springline.schemas import BoxObstacle, Problem

from .errors import IllConditionedError, SolverFailedError
from .scaling import data_weight, extents

Loc = tuple[str | int, ...]


def _far(problem: Problem) -> tuple[float, Loc]:
    """The farthest constraint centre or obstacle from the demonstrations' box, as a
    multiple of their extent, and its location."""
    samples = np.vstack([np.asarray(d.points, dtype=float) for d in problem.demonstrations])
    lo, hi = samples.min(axis=0), samples.max(axis=0)
    demo, _ = extents(problem)

    def gap(p: list[float]) -> float:
        x = np.asarray(p, dtype=float)
        return float(np.maximum(np.maximum(lo - x, x - hi), 0.0).max())

    best: tuple[float, Loc] = (0.0, ("demonstrations",))
    for i, c in enumerate(problem.constraints):
        best = max(best, (gap(c.center) / demo, ("constraints", i, "center")))
    for i, o in enumerate(problem.obstacles):
        if isinstance(o, BoxObstacle):
            far = max(gap(o.min), gap(o.max))
            best = max(best, (far / demo, ("obstacles", i, "min")))
        else:
            best = max(best, (gap(o.center) / demo, ("obstacles", i, "center")))
    return best


def causes(problem: Problem) -> list[tuple[Loc, str]]:
    """The located cause of ill-conditioning most likely for `problem` (one entry)."""
    _, smallest = data_weight(problem)
    stiff, name = max((problem.stretch, "stretch"), (problem.bend, "bend"))
    weight_ratio = stiff / smallest
    far, where = _far(problem)
    if weight_ratio >= far and weight_ratio > 1.0:
        return [
            (
                (name,),
                f"{stiff:g} is {weight_ratio:.1e} times the smallest weight of a sample in "
                "the objective: lower it, or raise the demonstrations' weights",
            )
        ]
    if far > 1.0:
        return [
            (
                where,
                f"lies {far:.1e} times the demonstrations' extent away from them: "
                "bring it nearer, or use demonstrations that span more",
            )
        ]
    return [(("demonstrations",), "the demonstrations cannot be resolved in double precision")]


@contextmanager
def certified(problem: Problem) -> Iterator[None]:
    """Turn a solver that cannot certify its answer, an overflow or a broken-down
    factorization inside the block into an IllConditionedError naming the cause."""
    try:
        yield
    except (SolverFailedError, ArithmeticError, np.linalg.LinAlgError) as exc:
        found = causes(problem)
        raise IllConditionedError(
            f"the problem is too ill-conditioned to solve in double precision ({exc}); "
            f"{'.'.join(map(str, found[0][0]))}: {found[0][1]}",
            found,
        ) from exc
