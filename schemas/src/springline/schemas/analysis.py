"""Perturbation analysis of one constraint, and families over obstacle confidence."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from ._base import Coordinate, LocatedErrors, Model, OpenModel
from .problem import Problem
from .results import Reproduction


class SensitivityRequest(Model):
    """Sweep the perturbation u of one point constraint from u_min to u_max."""

    problem: Problem
    constraint: str = Field(description="Id of the point constraint to perturb.")
    u_min: Coordinate | None = Field(default=None, description="Default: -radius (|u| <= 1e6).")
    u_max: Coordinate | Literal["auto"] = Field(
        default="auto", description="A number (|u| <= 1e6), or `auto`: just past u_upper."
    )
    samples: int = Field(default=50, ge=2, le=1000)
    reproductions: bool = Field(default=True, description="Include each sample's reproduction.")

    @model_validator(mode="after")
    def _check(self) -> SensitivityRequest:
        errors = LocatedErrors("SensitivityRequest")
        ids = {c.id: c for c in self.problem.constraints}
        target = ids.get(self.constraint)
        if target is None:
            known = ", ".join(sorted(ids)) or "none"
            errors.add(
                ("constraint",),
                f"unknown constraint id {self.constraint!r} (point constraints: {known})",
                self.constraint,
            )
            errors.raise_if_any()
        assert target is not None
        if self.u_min is not None and self.u_min < -target.radius:
            errors.add(("u_min",), f"u_min is below -radius = {-target.radius}", self.u_min)
        lo = self.u_min if self.u_min is not None else -target.radius
        if isinstance(self.u_max, float) and self.u_max <= lo:
            errors.add(("u_max",), f"u_max must exceed u_min = {lo}", self.u_max)
        errors.raise_if_any()
        return self


class SensitivitySample(OpenModel):
    """p*(u), the dual and the global lower bound p*(0) - lambda u at one u."""

    u: float
    objective: float
    dual: float
    lower_bound: float
    confidence: float | None = None
    reproduction: list[list[float]] | None = None


class SensitivityResult(OpenModel):
    """A perturbation sweep of one constraint."""

    constraint: str
    radius: float
    objective0: float = Field(description="p* at the problem's own perturbation.")
    dual0: float
    u_upper: float | None
    u_upper_tol: float | None = None
    samples: list[SensitivitySample]
    solver: dict[str, float | int | str] = Field(default_factory=dict)


Level = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]


class FamilyRequest(Model):
    """Reproductions of one problem at several obstacle confidence levels sigma_s."""

    problem: Problem
    levels: list[Level] = Field(
        default_factory=lambda: [0.0, 0.5, 1.0], min_length=1, max_length=100
    )


class FamilyResult(OpenModel):
    """One reproduction per level, in the order of `levels`."""

    levels: list[float]
    reproductions: list[Reproduction]


EXPORT = [
    "SensitivityRequest",
    "SensitivityResult",
    "SensitivitySample",
    "FamilyRequest",
    "FamilyResult",
]
