"""The problem document (RFC 9457) that carries every refusal, on every transport."""

from __future__ import annotations

import re
from typing import Any

from pydantic import Field, ValidationError

from ._base import OpenModel

TYPE_BASE = "https://springline.dev/problems/"
INVALID = TYPE_BASE + "invalid-input"
INFEASIBLE = TYPE_BASE + "infeasible"
TIMEOUT = TYPE_BASE + "timeout"
NOT_FOUND = TYPE_BASE + "not-found"
INTERNAL = TYPE_BASE + "internal"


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
