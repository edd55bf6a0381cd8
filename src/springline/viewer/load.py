"""Read what `springline view` shows: a Problem, or a Problem with its Reproduction."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from springline.schemas import Problem, Reproduction


@dataclass(frozen=True)
class Scene:
    """The problem to draw and its reproduction (solved here when the file had none)."""

    problem: Problem
    reproduction: Reproduction
    solved_here: bool


def parse(data: object) -> tuple[Problem, Reproduction | None]:
    """A Problem document, or `{"problem": ..., "reproduction": ...}` (a Reproduction
    document as `springline solve` prints it; `reproduction` may be absent)."""
    if isinstance(data, dict) and "problem" in data:
        rep = data.get("reproduction")
        return (
            Problem.model_validate(data["problem"]),
            Reproduction.model_validate(rep) if rep is not None else None,
        )
    return Problem.model_validate(data), None


def load(path: Path) -> Scene:
    """Read `path` and solve the problem through the engine when no reproduction is given."""
    problem, rep = parse(json.loads(Path(path).read_bytes()))
    if rep is not None:
        return Scene(problem, rep, solved_here=False)
    from springline import engine

    return Scene(problem, engine.solve(problem), solved_here=True)
