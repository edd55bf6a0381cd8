"""The three engine operations behind one function, shared by REST, zenoh and the CLI."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel

from springline import engine
from springline.schemas.operations import OPERATION_MODELS, OperationName
from springline.schemas.service import Limits

from ..policy import single_threaded
from .limits import check_limits
from .problems import Outcome, outcome_for


@dataclass(frozen=True, slots=True)
class Operation:
    """One engine verb: its request and result models and the engine function."""

    name: str
    request: type[BaseModel]
    result: type[BaseModel]
    run: Callable[..., BaseModel]


_ENGINE: dict[OperationName, Callable[..., BaseModel]] = {
    "reproduce": lambda r, **kw: engine.solve(r, **kw),
    "sensitivity": lambda r, **kw: engine.sensitivity(r, **kw),
    "family": lambda r, **kw: engine.family(r, **kw),
}
"""The engine function behind each operation (springline.schemas.operations names them)."""

OPERATIONS: dict[str, Operation] = {
    name: Operation(name, models.request, models.result, single_threaded(_ENGINE[name]))
    for name, models in OPERATION_MODELS.items()
}


def parse_request(
    name: OperationName,
    payload: bytes | str | dict[str, Any] | BaseModel,
    limits: Limits | None = None,
) -> BaseModel:
    """Validate `payload` (JSON bytes or text, a dict, or a model) as the request of `name`.

    Raises pydantic's ValidationError (located) or OperationError (a limit, located).
    """
    op = OPERATIONS[name]
    if isinstance(payload, op.request):
        request = payload
    elif isinstance(payload, bytes | str):  # JSON off the wire: its types as sent, strictly
        request = op.request.model_validate_json(payload, strict=True)
    elif isinstance(payload, BaseModel):
        request = op.request.model_validate(payload.model_dump())
    else:
        request = op.request.model_validate(payload)
    if limits is not None:
        check_limits(request, limits)
    return request


def serialize(result: BaseModel) -> bytes:
    """The one JSON encoding of a result, identical on every transport."""
    return result.model_dump_json(exclude_none=True).encode()


def run_operation(
    name: OperationName,
    payload: bytes | str | dict[str, Any] | BaseModel,
    *,
    limits: Limits | None = None,
    time_limit: float | None = None,
    progress: engine.Progress | None = None,
) -> bytes:
    """Validate, solve and serialise one request; the JSON bytes of the result.

    `name` is `reproduce`, `sensitivity` or `family`. Raises `OperationError` (carrying the
    problem document) for every refusal, or the engine's own exceptions; `problem_for(exc)`
    maps any of them to the one problem document. `progress` (sensitivity and family
    only) is the engine's progress callback.
    """
    if name not in OPERATIONS:
        raise KeyError(f"unknown operation {name!r} (one of {', '.join(OPERATIONS)})")
    request = parse_request(name, payload, limits)
    try:
        extra = {} if progress is None or name == "reproduce" else {"progress": progress}
        result = OPERATIONS[name].run(request, time_limit=time_limit, **extra)
    except engine.InvalidProblemError as exc:
        if name == "reproduce":
            raise
        # The engine locates errors in the Problem; the request holds it under `problem`.
        raise engine.InvalidProblemError(
            [(("problem", *loc), msg) for loc, msg in exc.errors]
        ) from None
    except engine.IllConditionedError as exc:
        if name == "reproduce":
            raise
        raise engine.IllConditionedError(
            exc.detail, [(("problem", *loc), msg) for loc, msg in exc.errors]
        ) from None
    return serialize(result)


def answer(
    name: OperationName,
    payload: bytes | str | dict[str, Any] | BaseModel,
    *,
    limits: Limits | None = None,
    time_limit: float | None = None,
    progress: engine.Progress | None = None,
) -> Outcome:
    """`run_operation` that never raises: the status and the result or problem bytes."""
    try:
        return Outcome(
            200,
            run_operation(name, payload, limits=limits, time_limit=time_limit, progress=progress),
        )
    except Exception as exc:
        return outcome_for(exc)
