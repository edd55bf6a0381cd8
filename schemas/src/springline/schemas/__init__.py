"""Springline wire contract: one set of immutable pydantic v2 models for every message.

The same JSON travels over REST, zenoh and the CLI (see docs: API.md).
"""

from .analysis import (
    FamilyRequest,
    FamilyResult,
    SensitivityRequest,
    SensitivityResult,
    SensitivitySample,
)
from .errors import ErrorItem, ProblemDocument, validation_problem
from .problem import BoxObstacle, Demonstration, Obstacle, PointConstraint, Problem, SphereObstacle
from .results import ConstraintResult, Energies, Reproduction, SolverInfo

__all__ = [
    "BoxObstacle",
    "ConstraintResult",
    "Demonstration",
    "Energies",
    "ErrorItem",
    "FamilyRequest",
    "FamilyResult",
    "Obstacle",
    "PointConstraint",
    "Problem",
    "ProblemDocument",
    "Reproduction",
    "SensitivityRequest",
    "SensitivityResult",
    "SensitivitySample",
    "SolverInfo",
    "SphereObstacle",
    "validation_problem",
]


def models_for_export() -> list[type]:
    """Every model whose JSON Schema is exported (new modules add theirs here)."""
    from . import analysis, errors, problem, results

    models: list[type] = []
    for module in (problem, results, analysis, errors):
        for name in getattr(module, "EXPORT", ()):
            models.append(getattr(module, name))
    return models
