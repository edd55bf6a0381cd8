"""Shared building blocks of the wire models: an immutable base, finite numbers, located errors."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from pydantic_core import InitErrorDetails, PydanticCustomError

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
"""A float that is neither NaN nor infinite (JSON has no such numbers; Python does)."""

Loc = tuple[str | int, ...]

SAFE_ID = r"^[A-Za-z0-9_-]+$"
"""Ids that travel in zenoh key expressions and URL paths: one safe key chunk (no `/`, `*`,
`$`, `?`, `#`)."""


class Model(BaseModel):
    """Immutable, closed model: unknown fields are refused, instances never change."""

    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)


class OpenModel(BaseModel):
    """Immutable result model that tolerates fields added by newer servers."""

    model_config = ConfigDict(frozen=True, extra="ignore", populate_by_name=True)


class LocatedErrors:
    """Collects `(loc, message)` pairs and raises them as one pydantic ValidationError.

    Raised inside a validator, pydantic merges the locations with the enclosing path, so a
    nested model still names the exact JSON location of the offending input.
    """

    def __init__(self, title: str) -> None:
        self.title = title
        self.items: list[InitErrorDetails] = []

    def add(self, loc: Sequence[str | int], msg: str, value: Any = None) -> None:
        """Record one error at `loc` (a JSON path) with a human message."""
        self.items.append(
            InitErrorDetails(
                type=PydanticCustomError("invalid", msg.replace("{", "{{").replace("}", "}}")),
                loc=tuple(loc),
                input=value,
            )
        )

    def raise_if_any(self) -> None:
        """Raise a ValidationError carrying every recorded error, if there is one."""
        if self.items:
            raise ValidationError.from_exception_data(self.title, self.items)


def matrix_errors(
    errors: LocatedErrors, loc: Loc, rows: Sequence[Sequence[float]], *, min_rows: int = 1
) -> int | None:
    """Check that `rows` is a non-empty rectangular matrix; return its width or None."""
    if len(rows) < min_rows:
        errors.add(loc, f"needs at least {min_rows} rows, got {len(rows)}", len(rows))
        return None
    width = len(rows[0])
    if width < 1:
        errors.add((*loc, 0), "a row needs at least one value", [])
        return None
    ok = True
    for i, row in enumerate(rows):
        if len(row) != width:
            errors.add((*loc, i), f"ragged array: row {i} has {len(row)} values, row 0 has {width}")
            ok = False
    return width if ok else None
