"""Springline Python SDK: the service over HTTP (`Client`, `AsyncClient`) and zenoh.

    from springline.client import Client, as_array

    with Client("http://127.0.0.1:8700") as client:
        result = client.reproduce(problem)
        path = as_array(result.reproduction)    # numpy, shape (N, d)

Every refusal raises a `ProblemError` subclass carrying the service's problem document; see
`springline.client._exceptions` for the tree.
"""

from springline.schemas import (
    FamilyRequest,
    FamilyResult,
    Problem,
    ProblemDocument,
    Reproduction,
    SensitivityRequest,
    SensitivityResult,
)
from springline.schemas.service import (
    Health,
    Limits,
    ReproductionPage,
    Skill,
    SkillPage,
    SkillSummary,
    StoredReproduction,
)
from springline.schemas.topology import TopologyError

from ._arrays import as_array, demonstration
from ._base import AUTO
from ._exceptions import (
    AuthenticationError,
    ConflictError,
    ConnectError,
    InfeasibleError,
    InvalidInputError,
    NoServiceError,
    NotFoundError,
    PayloadTooLargeError,
    ProblemError,
    RequestTimeout,
    ServerError,
    ServiceUnavailableError,
    SolverTimeoutError,
    SpringlineError,
    TransportError,
    error_for,
)
from ._http import AsyncClient, Client
from ._zenoh import Subscription, ZenohClient

__all__ = [
    "AUTO",
    "AsyncClient",
    "AuthenticationError",
    "Client",
    "ConflictError",
    "ConnectError",
    "FamilyRequest",
    "FamilyResult",
    "Health",
    "InfeasibleError",
    "InvalidInputError",
    "Limits",
    "NoServiceError",
    "NotFoundError",
    "PayloadTooLargeError",
    "Problem",
    "ProblemDocument",
    "ProblemError",
    "Reproduction",
    "ReproductionPage",
    "RequestTimeout",
    "SensitivityRequest",
    "SensitivityResult",
    "ServerError",
    "ServiceUnavailableError",
    "Skill",
    "SkillPage",
    "SkillSummary",
    "SolverTimeoutError",
    "SpringlineError",
    "StoredReproduction",
    "Subscription",
    "TopologyError",
    "TransportError",
    "ZenohClient",
    "as_array",
    "demonstration",
    "error_for",
]
