"""The application layer: one place that validates, solves and serialises, for every transport.

REST, zenoh and the CLI all call `run_operation` (or `answer`, its never-raising twin), so the
same request yields the same bytes everywhere, and `problem_for` turns every exception into one
problem document, in exactly one place.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .problems import OperationError, Outcome, exit_code, outcome_for, problem_for

if TYPE_CHECKING:
    from .operations import OPERATIONS, Operation, answer, parse_request, run_operation

_OPERATIONS = {"OPERATIONS", "Operation", "answer", "parse_request", "run_operation"}


def __getattr__(name: str) -> Any:
    """The operations (and with them the engine) load on first use: the service's front end
    never solves, so it starts without importing numpy, scipy or the engine."""
    if name in _OPERATIONS:
        from . import operations

        return getattr(operations, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "OPERATIONS",
    "Operation",
    "OperationError",
    "Outcome",
    "answer",
    "exit_code",
    "outcome_for",
    "parse_request",
    "problem_for",
    "run_operation",
]
