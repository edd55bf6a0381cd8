"""The problem document (RFC 9457) that carries every refusal, on every transport."""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

from pydantic import Field, ValidationError

from ._base import OpenModel

TYPE_BASE = "https://springline.dev/problems/"
INVALID = TYPE_BASE + "invalid-input"
INFEASIBLE = TYPE_BASE + "infeasible"
TIMEOUT = TYPE_BASE + "timeout"
ILL_CONDITIONED = TYPE_BASE + "ill-conditioned"
NOT_FOUND = TYPE_BASE + "not-found"
INTERNAL = TYPE_BASE + "internal"

EXIT_FAILED = 1
"""CLI exit code of any other refusal (a solver failure, an internal error)."""
EXIT_INVALID = 2
"""CLI exit code of invalid input (400, 413, 422 other than infeasible)."""
EXIT_INFEASIBLE = 3
"""CLI exit code of an infeasible problem."""
EXIT_TIMEOUT = 4
"""CLI exit code of a solver time limit."""
EXIT_ILL_CONDITIONED = 5
"""CLI exit code of a problem too ill-conditioned to certify in double precision."""

# The robot commands give 5-8 and 130 their own meanings (docs/bridge.md: they never solve);
# the service's clients and `serve`:
EXIT_UNREACHABLE = 9
"""CLI exit code when no service answered (`skills`, `health`: connection refused, none alive)."""
EXIT_STORE_UNREACHABLE = 10
"""`serve` could not open its skill store (database unreachable, refused or unusable)."""
EXIT_ADDRESS_IN_USE = 11
"""`serve` could not bind its HTTP address (the port is in use or not allowed)."""
EXIT_ZENOH = 12
"""`serve` could not start zenoh (a bad configuration, or an endpoint it cannot listen on)."""
EXIT_NOT_READY = 13
"""`health --ready`: the service answers but is not ready yet."""

EXIT_CODES: dict[int, str] = {
    0: "success",
    EXIT_FAILED: "any other refusal (a solver failure, an internal error, not found)",
    EXIT_INVALID: "invalid input or settings (400, 413, 422 other than infeasible)",
    EXIT_INFEASIBLE: "an infeasible problem",
    EXIT_TIMEOUT: "a solver time limit",
    EXIT_ILL_CONDITIONED: "a problem too ill-conditioned to certify in double precision",
    EXIT_UNREACHABLE: "no service answered",
    EXIT_STORE_UNREACHABLE: "serve: the skill store cannot be opened",
    EXIT_ADDRESS_IN_USE: "serve: the HTTP address cannot be bound",
    EXIT_ZENOH: "serve: zenoh cannot start with this configuration",
    EXIT_NOT_READY: "health --ready: the service is not ready",
}
"""Every exit code of the engine, service and operator commands, with its meaning."""


class ErrorItem(OpenModel):
    """One located error: `loc` is the JSON path of the offending input."""

    loc: list[str | int]
    msg: str


class ProblemDocument(OpenModel):
    """RFC 9457 problem details, with the located `errors` and, when infeasible, `constraints`."""

    type: str = Field(description="URI naming the kind of problem; ends in e.g. `infeasible`.")
    title: str
    status: int
    detail: str = ""
    errors: list[ErrorItem] = Field(default_factory=list)
    constraints: list[str] | None = Field(
        default=None, description="Ids of the constraints involved (infeasible problems)."
    )
    instance: str | None = None
    extra: dict[str, Any] | None = None


def problem_document(
    kind: str,
    detail: str,
    loc: Sequence[str | int] | None = None,
    *,
    status: int = 422,
    title: str | None = None,
    msg: str | None = None,
) -> ProblemDocument:
    """The problem document of a refusal of kind `kind` (`invalid-input`, `unreachable`, ...;
    its type is `TYPE_BASE + kind`, its title the kind in words unless given), with one
    located error at `loc` (its message `msg`, else `detail`) when `loc` is given."""
    return ProblemDocument(
        type=TYPE_BASE + kind,
        title=title or kind.replace("-", " ").capitalize(),
        status=status,
        detail=detail,
        errors=[ErrorItem(loc=list(loc), msg=detail if msg is None else msg)]
        if loc is not None
        else [],
    )


def exit_code(problem: ProblemDocument) -> int:
    """The CLI exit status for a refusal: 2 invalid input, 3 infeasible, 4 timeout,
    5 ill-conditioned, 1 other."""
    if problem.type.endswith("infeasible"):
        return EXIT_INFEASIBLE
    if problem.type.endswith("ill-conditioned"):
        return EXIT_ILL_CONDITIONED
    if problem.type.endswith("timeout"):
        return EXIT_TIMEOUT
    if problem.status in (400, 413, 422):
        return EXIT_INVALID
    return EXIT_FAILED


_UNION_TAG = re.compile(r"^(float|int|str|bool|none|.*\[.*\])$")
_OBSTACLE_KINDS = {"box", "sphere"}


def json_path(loc: tuple[str | int, ...]) -> list[str | int]:
    """pydantic's error location as a JSON path of the input: the members of a union that
    pydantic inserts (`sphere`, `float`, `literal['auto']`) are not in the document."""
    out: list[str | int] = []
    for part in loc:
        if isinstance(part, str) and (
            _UNION_TAG.match(part) or (part in _OBSTACLE_KINDS and out and isinstance(out[-1], int))
        ):
            continue
        out.append(part)
    return out


def validation_problem(exc: ValidationError, prefix: tuple[str | int, ...] = ()) -> ProblemDocument:
    """Turn a pydantic ValidationError into a 422 problem document naming every location."""
    items = [
        ErrorItem(loc=[*prefix, *json_path(e["loc"])], msg=e["msg"])
        for e in exc.errors(include_url=False, include_context=False)
    ]
    first = items[0] if items else None
    detail = f"{'.'.join(map(str, first.loc)) or 'body'}: {first.msg}" if first else "invalid"
    if len(items) > 1:
        detail += f" (and {len(items) - 1} more)"
    return ProblemDocument(
        type=INVALID, title="Invalid input", status=422, detail=detail, errors=items
    )


EXPORT = ["ProblemDocument", "ErrorItem"]
