"""The application layer: one place that validates, solves and serialises, for every transport.

REST, zenoh and the CLI all call `run_operation` (or `answer`, its never-raising twin), so the
same request yields the same bytes everywhere, and `problem_for` turns every exception into one
problem document, in exactly one place.
"""

from .operations import OPERATIONS, Operation, Outcome, answer, parse_request, run_operation
from .problems import OperationError, exit_code, outcome_for, problem_for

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
