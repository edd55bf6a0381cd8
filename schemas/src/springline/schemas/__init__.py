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
    """Every model named in the `EXPORT` list of a module of this package, module by module."""
    import importlib
    import pkgutil

    models: list[type] = []
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_") or info.name == "export":
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        models.extend(getattr(module, name) for name in getattr(module, "EXPORT", ()))
    return models
