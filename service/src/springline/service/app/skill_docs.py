"""Skill documents validated in a solver worker, so the front end never parses them.

A skill of the maximum size is megabytes of JSON: parsed on the front end, it held the GIL
(and so the event loop, /healthz included) for hundreds of milliseconds. The pool's workers
run `prepare_skill` and `prepare_demonstrations` instead; each answers a `Prepared` document
the front end stores without parsing: one small JSON header line (with each demonstration's
size in bytes), then every demonstration's canonical JSON back to back. The front end cuts
it at those sizes, one demonstration at a time, never the whole document in one call (a
10 MB `split` held its GIL for 10 ms).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pydantic import TypeAdapter, ValidationError

from springline.schemas import Demonstration, Problem
from springline.schemas.service import Limits, SkillCreate

from .limits import problem_errors
from .problems import INVALID, OperationError, Outcome, outcome_for

_DEMOS: TypeAdapter[Demonstration | list[Demonstration]] = TypeAdapter(
    Demonstration | list[Demonstration]
)

Errors = list[tuple[tuple[str | int, ...], str]]


@dataclass(frozen=True, slots=True)
class Prepared:
    """A validated skill or batch: its header (name, dim, defaults, points per demo, ...) and
    the canonical JSON of each demonstration."""

    header: dict[str, Any]
    demonstrations: list[str]

    def encode(self) -> bytes:
        """The worker's answer body."""
        demos = [d.encode() for d in self.demonstrations]
        head = json.dumps({**self.header, "sizes": [len(d) for d in demos]}).encode()
        return b"".join([head, b"\n", *demos])

    @classmethod
    def decode(cls, body: bytes) -> Prepared:
        """The document a worker answered (front end: one small json.loads, then each
        demonstration decoded from its slice of the body)."""
        end = body.index(b"\n")
        header = json.loads(body[:end])
        view = memoryview(body)
        demos = []
        start = end + 1
        for size in header.pop("sizes"):
            demos.append(str(view[start : start + size], "utf-8"))
            start += size
        return cls(header, demos)

    @property
    def points(self) -> int:
        """Samples of every demonstration together."""
        return sum(self.header["points"])


def demonstration_errors(
    demos: list[Demonstration], limits: Limits, loc: tuple[str | int, ...]
) -> Errors:
    """The limits a batch of demonstrations breaks on its own."""
    errors: Errors = []
    if len(demos) > limits.max_demonstrations:
        errors.append(
            (loc, f"{len(demos)} demonstrations exceed the limit of {limits.max_demonstrations}")
        )
    if demos and demos[0].dim > limits.max_dimensions:
        errors.append(
            (
                (*loc, 0, "points", 0),
                f"{demos[0].dim} dimensions exceed the limit of {limits.max_dimensions}",
            )
        )
    points = sum(len(d.points) for d in demos)
    if points > limits.max_points:
        errors.append((loc, f"{points} points exceed the limit of {limits.max_points}"))
    return errors


def _too_large(errors: Errors) -> OperationError:
    loc, msg = errors[0]
    return OperationError.make(
        422, INVALID, "Request too large", f"{'.'.join(map(str, loc))}: {msg}", errors
    )


def _canonical(demos: list[Demonstration]) -> list[str]:
    return [d.model_dump_json(exclude_none=True) for d in demos]


def _in_skill(loc: tuple[str | int, ...]) -> tuple[str | int, ...]:
    """A Problem's location as the skill document holds it (the rest under `defaults`)."""
    return loc if loc[:1] == ("demonstrations",) else ("defaults", *loc)


def prepare_skill(payload: bytes, limits: Limits) -> Prepared:
    """Validate a SkillCreate (strict JSON types), its size, and its defaults as a Problem
    over its demonstrations: defaults that could never be reproduced (`"nodes": -1`, a
    constraint of the wrong dimension, past a limit) are refused now, not at every reproduce."""
    create = SkillCreate.model_validate_json(payload, strict=True)
    errors = demonstration_errors(create.demonstrations, limits, ("demonstrations",))
    if errors:
        raise _too_large(errors)
    defaults = create.defaults.set_fields()
    checked = {**defaults, "demonstrations": create.demonstrations}
    if "nodes" not in defaults and len(create.demonstrations[0].points) < 3:
        # N defaults to the first demonstration's length: under 3, every reproduce must set
        # `nodes`, and nothing in the defaults is at fault
        checked["nodes"] = 3
    try:
        problem = Problem.model_validate(checked)
    except ValidationError as exc:
        found = [(_in_skill(tuple(e["loc"])), str(e["msg"])) for e in exc.errors()]
        loc, msg = found[0]
        raise OperationError.make(
            422, INVALID, "Invalid input", f"{'.'.join(map(str, loc))}: {msg}", found
        ) from None
    # the demonstrations' own limits are checked above; a long first demonstration is no
    # fault of the defaults (a reproduce may set `nodes`)
    errors = [
        (_in_skill(loc), msg)
        for loc, msg in problem_errors(problem, limits)
        if loc[:1] != ("demonstrations",)
    ]
    if errors:
        raise _too_large(errors)
    header = {
        "name": create.name,
        "description": create.description,
        "dim": create.demonstrations[0].dim,
        "defaults": defaults,
        "points": [len(d.points) for d in create.demonstrations],
    }
    return Prepared(header, _canonical(create.demonstrations))


def prepare_demonstrations(payload: bytes, limits: Limits) -> Prepared:
    """Validate one Demonstration or a non-empty list of them (strict JSON types), a batch
    within the limits on its own (the skill's totals are the store's to check)."""
    parsed = _DEMOS.validate_json(payload, strict=True)
    demos = parsed if isinstance(parsed, list) else [parsed]
    if not demos:
        raise OperationError.make(
            422,
            INVALID,
            "Invalid input",
            "body: needs at least one demonstration",
            [(("body",), "needs at least one demonstration, got an empty list")],
        )
    dims = {d.dim for d in demos}
    if len(dims) > 1:
        first = demos[0].dim
        i = next(i for i, d in enumerate(demos) if d.dim != first)
        raise OperationError.make(
            422,
            INVALID,
            "Invalid input",
            f"{i}.points: demonstration {i} has {demos[i].dim} dimensions, demonstration 0 {first}",
            [((i, "points"), f"has {demos[i].dim} dimensions, demonstration 0 has {first}")],
        )
    errors = demonstration_errors(demos, limits, ())
    if errors:
        raise _too_large(errors)
    header = {"dim": demos[0].dim, "points": [len(d.points) for d in demos]}
    return Prepared(header, _canonical(demos))


PREPARERS: dict[str, Callable[[bytes, Limits], Prepared]] = {
    "skill.create": prepare_skill,
    "skill.demonstrations": prepare_demonstrations,
}
"""The worker operations that validate skill documents (beside the engine's)."""


def prepare(name: str, payload: bytes, limits: Limits) -> Outcome:
    """Run a preparer; 200 with the `Prepared` body, or the refusal's problem document."""
    try:
        return Outcome(200, PREPARERS[name](payload, limits).encode())
    except Exception as exc:
        return outcome_for(exc)
