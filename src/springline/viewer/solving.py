"""What `springline view` computes before it can draw a reproduction: the solve (when the
file has no reproduction) and the family over the obstacle confidence.

`start` runs them in a forked process where the platform forks, so that importing the
engine (scipy, ~1.3 s) and solving overlap with importing viser and starting its server in
the parent (imports hold the interpreter lock: a thread would not overlap them). The child
sends the results back as JSON; `Pending.result` validates them into the schema models.
"""

from __future__ import annotations

import multiprocessing
import sys
from dataclasses import dataclass
from typing import Any

from springline.schemas import FamilyRequest, Problem, Reproduction


def family_of(
    problem: Problem, rep: Reproduction, levels: list[float]
) -> dict[float, Reproduction]:
    """The reproduction at the problem's own level, plus the family at `levels` (only
    when there are obstacles: the level changes nothing otherwise)."""
    own = problem.obstacle_confidence
    out = {own: rep}
    others = sorted({float(v) for v in levels} - {own})
    if problem.obstacles and others:
        from springline import engine

        fam = engine.family(FamilyRequest(problem=problem, levels=others))
        out.update(zip(others, fam.reproductions, strict=True))
    return out


def compute(
    problem: Problem, rep: Reproduction | None, levels: list[float]
) -> dict[float, Reproduction]:
    """Solve `problem` when `rep` is None, then the family at `levels` (in this process)."""
    if rep is None:
        from springline import engine

        rep = engine.solve(problem)
    return family_of(problem, rep, levels)


def _child(problem: Problem, rep: Reproduction | None, levels: list[float], conn: Any) -> None:
    """The forked process: `compute`, its results as JSON, or the exception."""
    try:
        out = compute(problem, rep, levels)
        conn.send(("ok", {level: r.model_dump_json() for level, r in out.items()}))
    except BaseException as exc:  # reported in the parent, which raises it
        try:
            conn.send(("error", exc))
        except Exception:  # an exception that does not pickle
            conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))
    finally:
        conn.close()


@dataclass
class Pending:
    """The reproduction and family being computed (in a child process, or already here)."""

    _done: dict[float, Reproduction] | None = None
    _conn: Any = None
    _proc: Any = None

    @property
    def forked(self) -> bool:
        """Whether a child process computes it."""
        return self._proc is not None

    @property
    def exitcode(self) -> int | None:
        """The child's exit code once it has ended (None without a child, or running)."""
        return None if self._proc is None else self._proc.exitcode

    def result(self) -> dict[float, Reproduction]:
        """The family by level (the problem's own level included); waits for the child and
        raises what it raised."""
        if self._done is None:
            try:
                status, payload = self._conn.recv()
            except EOFError:
                raise RuntimeError(
                    f"the solving process ended with exit code {self._proc.exitcode}"
                ) from None
            finally:
                self._proc.join()
            if status == "error":
                raise payload
            self._done = {
                level: Reproduction.model_validate_json(r) for level, r in payload.items()
            }
        return self._done


def forks() -> bool:
    """Whether `start` forks here: Linux only (fork is unsafe on macOS, absent on Windows)."""
    return sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()


def start(problem: Problem, rep: Reproduction | None, levels: list[float]) -> Pending:
    """Begin `compute`: in a forked child when the platform forks and there is something to
    compute, else here and now. Call before any thread starts (fork copies only this one)."""
    needs_family = bool(problem.obstacles) and bool(
        {float(v) for v in levels} - {problem.obstacle_confidence}
    )
    if (rep is not None and not needs_family) or not forks():
        return Pending(_done=compute(problem, rep, levels))
    import numpy  # noqa: F401  (both sides need it: imported once, before the fork)

    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(problem, rep, levels, child), daemon=True)
    proc.start()
    child.close()
    return Pending(_conn=parent, _proc=proc)
