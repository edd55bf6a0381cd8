"""The confidence engine: elastic-map QP, exact duals, perturbation analysis, pruning.

Pure mathematics (numpy, scipy, piqp, clarabel): no I/O, no FastAPI, no zenoh. It
leaves process-wide state alone (BLAS thread pools, the garbage collector): that is the
caller's policy (the service's is `springline.service.policy`).
The public API takes and returns the schema models:

    solve(problem) -> Reproduction
    sensitivity(request) -> SensitivityResult
    family(request) -> FamilyResult

`sensitivity` and `family` take an optional `progress(done, total)` callback (`Progress`).
"""

from .api import Progress, family, sensitivity, solve
from .errors import (
    EngineError,
    IllConditionedError,
    InfeasibleError,
    InvalidProblemError,
    SolverFailedError,
    SolverTimeoutError,
)

__all__ = [
    "EngineError",
    "IllConditionedError",
    "InfeasibleError",
    "InvalidProblemError",
    "Progress",
    "SolverFailedError",
    "SolverTimeoutError",
    "family",
    "sensitivity",
    "solve",
]
