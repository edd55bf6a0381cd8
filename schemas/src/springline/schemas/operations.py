"""The engine operations by name, with their request and result models: the one table REST,
zenoh, the SDK and the CLI name them from (REST `POST /v1/<name>`, zenoh
`springline/v1/<name>`)."""

from __future__ import annotations

from typing import Literal, NamedTuple, get_args

from pydantic import BaseModel

from .analysis import FamilyRequest, FamilyResult, SensitivityRequest, SensitivityResult
from .problem import Problem
from .results import Reproduction

OperationName = Literal["reproduce", "sensitivity", "family"]
OPERATION_NAMES: tuple[OperationName, ...] = get_args(OperationName)


class OperationModels(NamedTuple):
    """One operation's request and result models."""

    request: type[BaseModel]
    result: type[BaseModel]


OPERATION_MODELS: dict[OperationName, OperationModels] = {
    "reproduce": OperationModels(Problem, Reproduction),
    "sensitivity": OperationModels(SensitivityRequest, SensitivityResult),
    "family": OperationModels(FamilyRequest, FamilyResult),
}
assert tuple(OPERATION_MODELS) == OPERATION_NAMES
