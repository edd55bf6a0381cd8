"""Every exception becomes one RFC 9457 problem document, here and nowhere else."""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass

from pydantic import ValidationError

from springline.schemas import ErrorItem, ProblemDocument, validation_problem
from springline.schemas.errors import (
    ILL_CONDITIONED,
    INFEASIBLE,
    INTERNAL,
    INVALID,
    NOT_FOUND,
    TIMEOUT,
    TYPE_BASE,
)
from springline.schemas.errors import exit_code as exit_code  # the CLI's, re-exported

log = logging.getLogger("springline.service")

UNAUTHORIZED = TYPE_BASE + "unauthorized"
CONFLICT = TYPE_BASE + "conflict"
TOO_LARGE = TYPE_BASE + "payload-too-large"
OVERLOADED = TYPE_BASE + "overloaded"
UNAVAILABLE = TYPE_BASE + "unavailable"
ABANDONED = TYPE_BASE + "abandoned"
ABANDONED_STATUS = 499
"""A request whose client disconnected first (nginx's "client closed request"); no client
ever reads it, the metrics count it apart from the service's own refusals."""
SOLVER_FAILED = TYPE_BASE + "solver-failed"
NOT_IMPLEMENTED = TYPE_BASE + "not-implemented"
HTTP_ERROR = TYPE_BASE + "http"

RETRY_AFTER = 1
"""Seconds a client refused with 503 (overloaded, timed out) is told to wait (Retry-After)."""

JSON = "application/json"
PROBLEM_JSON = "application/problem+json"


class OperationError(Exception):
    """A refusal that already knows its problem document (raised by the application layer)."""

    def __init__(self, problem: ProblemDocument) -> None:
        self.problem = problem
        super().__init__(f"{problem.status} {problem.title}: {problem.detail}")

    @property
    def status(self) -> int:
        """The HTTP status of the problem."""
        return self.problem.status

    @classmethod
    def make(
        cls,
        status: int,
        type_: str,
        title: str,
        detail: str = "",
        errors: list[tuple[tuple[str | int, ...], str]] | None = None,
    ) -> OperationError:
        """Build the error from its parts."""
        items = [ErrorItem(loc=list(loc), msg=msg) for loc, msg in errors or []]
        return cls(
            ProblemDocument(type=type_, title=title, status=status, detail=detail, errors=items)
        )


@dataclass(frozen=True, slots=True)
class Outcome:
    """What a transport sends back: a status and the JSON bytes (result or problem document)."""

    status: int
    body: bytes

    @property
    def ok(self) -> bool:
        """True for a result, False for a problem document."""
        return self.status < 400

    @property
    def media_type(self) -> str:
        """The content type of `body`."""
        return JSON if self.ok else PROBLEM_JSON


def problem_for(exc: BaseException) -> ProblemDocument:
    """The problem document for any exception (unknown ones become a 500 that leaks nothing)."""
    if isinstance(exc, OperationError):
        return exc.problem
    if isinstance(exc, ValidationError):
        return validation_problem(exc)
    engine_doc = _engine_problem(exc)
    if engine_doc is not None:
        return engine_doc
    if isinstance(exc, NotImplementedError):
        return ProblemDocument(
            type=NOT_IMPLEMENTED, title="Not implemented", status=501, detail=str(exc)
        )
    log.exception("unexpected error", exc_info=exc)
    return ProblemDocument(
        type=INTERNAL, title="Internal error", status=500, detail=type(exc).__name__
    )


def timeout_problem(detail: str) -> ProblemDocument:
    """503 `timeout`: the solve ran past its time limit."""
    return ProblemDocument(
        type=TIMEOUT,
        title="Solver time limit reached",
        status=503,
        detail=detail or "the solve ran past its time limit",
    )


def _engine_problem(exc: BaseException) -> ProblemDocument | None:
    """The document of an engine error, None for any other exception. The engine is not
    imported for this: an instance of its errors exists only once its module is loaded (the
    service's front end never loads it, its workers and the CLI do)."""
    errors = sys.modules.get("springline.engine.errors")
    if errors is None:
        return None
    if isinstance(exc, errors.InvalidProblemError):
        items = [ErrorItem(loc=list(loc), msg=msg) for loc, msg in exc.errors]
        return ProblemDocument(
            type=INVALID, title="Invalid input", status=422, detail=str(exc), errors=items
        )
    if isinstance(exc, errors.InfeasibleError):
        return ProblemDocument(
            type=INFEASIBLE,
            title="Infeasible problem",
            status=422,
            detail=exc.detail,
            constraints=list(exc.constraints),
        )
    if isinstance(exc, errors.IllConditionedError):
        return ProblemDocument(
            type=ILL_CONDITIONED,
            title="Ill-conditioned problem",
            status=422,
            detail=exc.detail,
            errors=[ErrorItem(loc=list(loc), msg=msg) for loc, msg in exc.errors],
        )
    if isinstance(exc, errors.SolverTimeoutError):
        return timeout_problem(str(exc))
    if isinstance(exc, errors.SolverFailedError):
        return ProblemDocument(
            type=SOLVER_FAILED, title="Solver failed", status=500, detail=str(exc)
        )
    return None


def outcome_for(exc: BaseException) -> Outcome:
    """The outcome (status and problem bytes) for any exception."""
    doc = problem_for(exc)
    return Outcome(doc.status, doc.model_dump_json(exclude_none=True).encode())


def not_found(what: str, ident: str) -> OperationError:
    """404 for a missing resource."""
    return OperationError.make(404, NOT_FOUND, "Not found", f"no {what} with id {ident!r}")
