"""Public engine verbs: solve, sensitivity, family (schema models in, schema models out)."""

from __future__ import annotations

from springline.schemas import (
    FamilyRequest,
    FamilyResult,
    Problem,
    Reproduction,
    SensitivityRequest,
    SensitivityResult,
)


def solve(problem: Problem, *, time_limit: float | None = None) -> Reproduction:
    """Solve one problem: reproduction, every dual, confidence, clearance."""
    raise NotImplementedError


def sensitivity(
    request: SensitivityRequest, *, time_limit: float | None = None
) -> SensitivityResult:
    """Sweep the perturbation of one point constraint (set up once, warm-started)."""
    raise NotImplementedError


def family(request: FamilyRequest, *, time_limit: float | None = None) -> FamilyResult:
    """Reproductions at several obstacle confidence levels (set up once, warm-started)."""
    raise NotImplementedError
