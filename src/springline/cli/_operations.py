"""One request, one operation, one serialisation: the path every front end shares.

`execute(name, payload)` validates the JSON payload with the schema model of the
operation, runs the engine and returns the result JSON; every refusal raises
OperationError carrying its RFC 9457 problem document.
"""

from __future__ import annotations

from pydantic import BaseModel, ValidationError

from springline.schemas import (
    FamilyRequest,
    Problem,
    ProblemDocument,
    SensitivityRequest,
    validation_problem,
)
from springline.schemas.errors import INFEASIBLE, INTERNAL, INVALID, TIMEOUT, ErrorItem

REQUESTS: dict[str, type[BaseModel]] = {
    "reproduce": Problem,
    "sensitivity": SensitivityRequest,
    "family": FamilyRequest,
}


class OperationError(Exception):
    """A refusal, with the problem document to send."""

    def __init__(self, document: ProblemDocument) -> None:
        self.document = document
        super().__init__(document.detail)


def execute(name: str, payload: bytes | str, *, time_limit: float | None = None) -> str:
    """Run operation `name` on a JSON payload; the result as JSON text."""
    from springline.service import engine

    model = REQUESTS[name]
    try:
        request = model.model_validate_json(payload)
    except ValidationError as exc:
        raise OperationError(validation_problem(exc)) from None
    verbs = {"reproduce": engine.solve, "sensitivity": engine.sensitivity, "family": engine.family}
    try:
        result = verbs[name](request, time_limit=time_limit)
    except engine.InvalidProblemError as exc:
        items = [ErrorItem(loc=list(loc), msg=msg) for loc, msg in exc.errors]
        prefix = [] if name == "reproduce" else ["problem"]
        items = [ErrorItem(loc=prefix + i.loc, msg=i.msg) for i in items]
        raise OperationError(
            ProblemDocument(
                type=INVALID,
                title="Invalid input",
                status=422,
                detail=str(exc),
                errors=items,
            )
        ) from None
    except engine.InfeasibleError as exc:
        raise OperationError(
            ProblemDocument(
                type=INFEASIBLE,
                title="Infeasible problem",
                status=422,
                detail=exc.detail,
                constraints=exc.constraints,
            )
        ) from None
    except engine.SolverTimeoutError as exc:
        raise OperationError(
            ProblemDocument(
                type=TIMEOUT,
                title="Solver time limit reached",
                status=503,
                detail=str(exc),
            )
        ) from None
    except engine.SolverFailedError as exc:
        raise OperationError(
            ProblemDocument(
                type=INTERNAL,
                title="Solver failure",
                status=500,
                detail=str(exc),
            )
        ) from None
    return result.model_dump_json(exclude_none=True)
