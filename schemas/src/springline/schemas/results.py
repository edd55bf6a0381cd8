"""The Reproduction: the result of solving a Problem (API.md, "Reproduction")."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ._base import OpenModel


class Energies(OpenModel):
    """The three terms of the objective p* (their sum is `objective`)."""

    approximation: float
    stretching: float
    bending: float


class ConstraintResult(OpenModel):
    """One constraint of the final problem: its dual, value and confidence."""

    id: str
    kind: Literal["point", "obstacle"]
    node: int = Field(description="Resolved node index 0..N-1.")
    dual: float = Field(ge=0, description="Lagrange multiplier lambda >= 0 (dp*/du = -lambda).")
    active: bool = Field(description="The constraint is tight at the optimum.")
    value: float = Field(description="f_i(x*) = ||y - x_j|| - r over its dims (<= perturbation).")
    radius: float
    perturbation: float
    dual_unique: bool = Field(
        default=True,
        description="False where the multiplier is not unique (radius + u = 0): `dual` is then "
        "the smallest valid multiplier, a lower bound; use a small radius if the dual matters.",
    )
    u_upper: float | None = Field(
        default=None, description="Smallest u at which the constraint is inactive (point only)."
    )
    u_upper_tol: float | None = Field(default=None, description="Tolerance of u_upper.")
    confidence: float | None = Field(default=None, description="sigma_c in [0, 1].")
    critical: bool | None = Field(default=None, description="Obstacle: in the critical set.")
    obstacle: str | None = Field(default=None, description="Obstacle id (obstacle entries).")


class SolverInfo(OpenModel):
    """What ran and how long it took."""

    name: str
    status: str
    iterations: int = 0
    setup_ms: float = 0.0
    solve_ms: float = 0.0
    rounds: int = 1
    kkt_residual: float | None = Field(default=None, description="Max scaled KKT residual.")


class SegmentConstraint(OpenModel):
    """A half-space that keeps one end of a segment clear of an obstacle (segment_clearance)."""

    obstacle: str
    segment: int = Field(description="Segment index j: the segment from node j to node j + 1.")
    node: int
    dual: float = Field(ge=0)


class Reproduction(OpenModel):
    """An optimal reproduction with every dual, confidence and the clearance."""

    reproduction: list[list[float]] = Field(description="N x d nodes.")
    objective: float = Field(description="p*, the sum of `energies`.")
    energies: Energies
    constraints: list[ConstraintResult]
    pruned: list[str] = Field(default_factory=list, description="Obstacle constraints dropped.")
    critical: list[str] = Field(default_factory=list, description="The critical obstacle set.")
    confidence: float | None = Field(default=None, description="Least shaping confidence.")
    clearance: float | None = Field(default=None, description="Polyline distance to obstacles.")
    solver: SolverInfo
    segments: list[SegmentConstraint] = Field(
        default_factory=list, description="Segment-clearance half-spaces in the final problem."
    )


EXPORT = ["Reproduction", "ConstraintResult", "Energies", "SolverInfo", "SegmentConstraint"]
