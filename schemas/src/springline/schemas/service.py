"""Service messages: skills and their reproductions, limits, health (API.md, "skills")."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from ._base import FiniteFloat, LocatedErrors, Model, OpenModel, Stiffness
from .errors import ProblemDocument
from .problem import (
    Demonstration,
    Obstacle,
    PointConstraint,
    Problem,
    demonstration_dim_errors,
)
from .results import Reproduction

PARAMETER_FIELDS = tuple(name for name in Problem.model_fields if name != "demonstrations")
"""The fields of a Problem that a skill may store as defaults and a reproduce request may set."""


class ProblemParameters(Model):
    """Every field of a Problem except `demonstrations`, all optional (unset: the default).

    A skill stores these as its defaults; reproducing a skill takes them again, and the values
    of the request override the skill's own.
    """

    nodes: int | None = Field(default=None, ge=3, description="N >= 3.")
    association: Literal["time", "nearest"] | None = None
    association_rounds: int | None = Field(default=None, ge=1, le=100)
    stretch: Stiffness | None = Field(default=None, description="0 to 1e6.")
    bend: Stiffness | None = Field(default=None, description="0 to 1e6.")
    normalize: bool | None = None
    constraints: list[PointConstraint] | None = None
    obstacles: list[Obstacle] | None = None
    obstacle_dims: list[int] | None = None
    obstacle_confidence: FiniteFloat | None = Field(default=None, ge=0, le=1)
    obstacle_scope: Literal["critical", "all"] | None = None
    prune: bool | None = None
    segment_clearance: bool | None = None
    confidence: bool | None = None

    def set_fields(self) -> dict[str, Any]:
        """The fields given explicitly, as JSON-ready values."""
        return self.model_dump(mode="json", exclude_unset=True, exclude_none=True)


class SkillCreate(Model):
    """A new skill: a name, one or more demonstrations and default problem parameters."""

    name: str = Field(min_length=1, max_length=200, description="Human name (not unique).")
    demonstrations: list[Demonstration] = Field(min_length=1)
    defaults: ProblemParameters = Field(default_factory=ProblemParameters)
    description: str = Field(default="", max_length=10_000)

    @model_validator(mode="after")
    def _check(self) -> SkillCreate:
        errors = LocatedErrors("SkillCreate")
        demonstration_dim_errors(errors, self.demonstrations)
        errors.raise_if_any()
        return self


class SkillSummary(OpenModel):
    """A skill without its demonstrations (list entries)."""

    id: str
    name: str
    description: str = ""
    dim: int = Field(description="Number of dimensions d of its demonstrations.")
    demonstrations: int = Field(description="How many demonstrations it holds.")
    reproductions: int = Field(default=0, description="How many reproductions are stored.")
    created_at: float = Field(description="Seconds since the Unix epoch.")


class Skill(OpenModel):
    """A stored skill with its demonstrations and default parameters."""

    id: str
    name: str
    description: str = ""
    dim: int
    demonstrations: list[Demonstration]
    defaults: dict[str, Any] = Field(default_factory=dict)
    reproductions: int = 0
    created_at: float


class SkillPage(OpenModel):
    """One page of skills, newest first; `next_offset` is null on the last page."""

    items: list[SkillSummary]
    total: int
    offset: int
    limit: int
    next_offset: int | None = None


class StoredReproduction(OpenModel):
    """A reproduction of a skill: the parameters it was asked with and the result."""

    id: str
    skill_id: str
    created_at: float
    request: dict[str, Any] = Field(description="The ProblemParameters of the request.")
    result: Reproduction


class ReproductionPage(OpenModel):
    """One page of a skill's stored reproductions, newest first."""

    items: list[StoredReproduction]
    total: int
    offset: int
    limit: int
    next_offset: int | None = None


class Limits(OpenModel):
    """The limits this service enforces (larger requests are refused with 422 or 413)."""

    max_nodes: int
    max_dimensions: int
    max_demonstrations: int = Field(
        description="Demonstrations in one request, and in one skill across all its batches."
    )
    max_points: int = Field(
        description="Demonstration samples in one request, and in one skill, all together."
    )
    max_constraints: int
    max_obstacles: int
    max_samples: int = Field(description="Sensitivity samples.")
    max_levels: int = Field(description="Family levels.")
    max_body_bytes: int
    time_limit: float = Field(description="Seconds a solve may take before 503 timeout.")


class DemonstrationsRefusal(Model):
    """Service -> everyone, on `springline/v1/skills/<id>/refusals`: a batch of demonstrations
    published on `.../demonstrations` was refused (too large, the skill full, invalid, no such
    skill); nothing of it was stored."""

    stamp: FiniteFloat = Field(ge=0, description="Seconds since the Unix epoch.")
    seq: int = Field(ge=0, description="Counts up per service instance.")
    instance: str = Field(description="The service instance that refused it.")
    skill: str = Field(description="The skill id of the key it was published on.")
    problem: ProblemDocument = Field(description="Why, naming the offending input.")


class PoolStatus(OpenModel):
    """The solver worker pool."""

    workers: int
    busy: int
    queued: int
    up: int | None = Field(
        default=None, description="Workers warmed up and taking requests (the rest starting)."
    )


class Health(OpenModel):
    """`/healthz` and `/readyz`: the process answers; `ready` once it can serve solves."""

    status: Literal["ok", "starting", "unavailable"]
    ready: bool
    instance: str
    version: str
    pool: PoolStatus | None = None
    store: str | None = None
    zenoh: bool | None = None


EXPORT = [
    "ProblemParameters",
    "SkillCreate",
    "SkillSummary",
    "Skill",
    "SkillPage",
    "StoredReproduction",
    "ReproductionPage",
    "Limits",
    "DemonstrationsRefusal",
    "PoolStatus",
    "Health",
]
