"""The confidence engine: elastic-map QP, exact duals, perturbation analysis, pruning.

Pure mathematics (numpy, scipy.sparse, osqp, clarabel): no I/O, no FastAPI, no zenoh.
The public API takes and returns the schema models:

    solve(problem) -> Reproduction
    sensitivity(request) -> SensitivityResult
    family(request) -> FamilyResult
"""

from .api import family, sensitivity, solve
from .errors import (
    EngineError,
    InfeasibleError,
    InvalidProblemError,
    SolverFailedError,
    SolverTimeoutError,
)

__all__ = [
    "EngineError",
    "InfeasibleError",
    "InvalidProblemError",
    "SolverFailedError",
    "SolverTimeoutError",
    "family",
    "sensitivity",
    "solve",
]
