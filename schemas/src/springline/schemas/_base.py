"""Shared building blocks of the wire models: an immutable base, finite numbers, located errors."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from pydantic_core import InitErrorDetails, PydanticCustomError

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
"""A float that is neither NaN nor infinite (JSON has no such numbers; Python does)."""

COORDINATE_MAX = 1e6
"""Largest magnitude of a coordinate, radius or perturbation of a Problem (in the units of the
demonstrations, metres for a robot: 1,000 km). The engine rescales every accepted problem to
unit size internally, so this bounds the spread of the data, not its precision."""
WEIGHT_MIN = 1e-6
"""Smallest weight of a demonstration."""
WEIGHT_MAX = 1e6
"""Largest weight of a demonstration, and largest `stretch` and `bend`: twelve orders of
magnitude between the terms of the objective, which double precision still resolves."""
TIME_MAX = 1e12
"""Largest magnitude of a demonstration timestamp (seconds: about 31,700 years, so Unix
times fit)."""

Coordinate = Annotated[float, Field(ge=-COORDINATE_MAX, le=COORDINATE_MAX, allow_inf_nan=False)]
"""A coordinate (or a perturbation): finite, |x| <= COORDINATE_MAX."""
Length = Annotated[float, Field(ge=0, le=COORDINATE_MAX, allow_inf_nan=False)]
"""A radius: 0 <= r <= COORDINATE_MAX."""
Weight = Annotated[float, Field(ge=WEIGHT_MIN, le=WEIGHT_MAX, allow_inf_nan=False)]
"""A demonstration's weight: WEIGHT_MIN <= w <= WEIGHT_MAX."""
Stiffness = Annotated[float, Field(ge=0, le=WEIGHT_MAX, allow_inf_nan=False)]
"""`stretch` or `bend`: 0 <= alpha <= WEIGHT_MAX."""
Time = Annotated[float, Field(ge=-TIME_MAX, le=TIME_MAX, allow_inf_nan=False)]
"""A timestamp of a demonstration sample (s): |t| <= TIME_MAX."""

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
