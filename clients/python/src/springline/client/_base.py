"""What every client shares: configuration, request building and response decoding.

A `Call` describes one request independently of the transport: the HTTP method and path, the
zenoh key, the JSON body, the result model and whether it is safe to retry. `Client`,
`AsyncClient` and `ZenohClient` only send calls.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from pydantic import BaseModel, TypeAdapter, ValidationError

from springline.schemas import (
    Demonstration,
    FamilyResult,
    Reproduction,
    SensitivityResult,
    validation_problem,
)
from springline.schemas.operations import OPERATION_MODELS, OperationName
from springline.schemas.service import (
    Health,
    Limits,
    ProblemParameters,
    ReproductionPage,
    Skill,
    SkillCreate,
    SkillPage,
    StoredReproduction,
)

from ._arrays import to_wire
from ._exceptions import InvalidInputError, error_for, problem_from_bytes
from ._types import ArrayLike, JSONLike

T = TypeVar("T")

AUTO = "auto"
"""`idempotency_key=AUTO` (the default) sends a fresh key, which makes the call retryable."""

_DEMOS = TypeAdapter(list[Demonstration])


@dataclass(frozen=True, slots=True)
class Call(Generic[T]):
    """One request, transport-neutral."""

    method: str
    path: str
    key: str
    result: Any
    body: bytes | None = None
    params: dict[str, str] = field(default_factory=dict)
    headers: dict[str, str] = field(default_factory=dict)
    idempotent: bool = True
    expect_empty: bool = False
    accept: tuple[int, ...] = ()
    """Error statuses whose body is the result all the same (`/readyz`: 503 with a Health)."""

    def decode(self, body: bytes) -> T:
        """The typed result of a successful answer."""
        if self.result is None:
            return None  # type: ignore[return-value]
        if isinstance(self.result, TypeAdapter):
            return self.result.validate_json(body)
        return self.result.model_validate_json(body)


def _model(model: type[BaseModel], value: JSONLike | None, validate: bool, **extra: Any) -> bytes:
    """JSON bytes of `value` as `model`, validated here first (the server's located errors)."""
    data = to_wire(value) if value is not None else {}
    data = {**data, **{k: to_wire(v) for k, v in extra.items() if v is not None}}
    if not validate:
        import json

        return json.dumps(data).encode()
    try:
        return model.model_validate(data).model_dump_json(exclude_unset=True).encode()
    except ValidationError as exc:
        raise InvalidInputError(validation_problem(exc)) from None


class BaseClient:
    """Configuration and request building for every transport.

    Parameters
    ----------
    timeout : float
        Seconds to wait for one answer (a solve included).
    retries : int
        Extra attempts for idempotent calls after a connection failure or a 502/503/504 that is
        not a solver timeout; non-idempotent calls are never retried.
    validate : bool
        Validate requests locally first (a refusal costs no round trip and carries the same
        problem document the service would send).
    """

    def __init__(self, *, timeout: float = 60.0, retries: int = 2, validate: bool = True) -> None:
        self.timeout = timeout
        self.retries = retries
        self.validate = validate

    # -- engine operations ------------------------------------------------------------------------

    def _operation(
        self, name: OperationName, request: JSONLike | None, fields: Mapping[str, Any]
    ) -> Call[Any]:
        """POST /v1/<name> (zenoh springline/v1/<name>) with the operation's request model."""
        models = OPERATION_MODELS[name]
        body = _model(models.request, request, self.validate, **fields)
        return Call("POST", f"/v1/{name}", name, models.result, body)

    def _reproduce(self, problem: JSONLike | None, fields: Mapping[str, Any]) -> Call[Reproduction]:
        return self._operation("reproduce", problem, fields)

    def _sensitivity(
        self, request: JSONLike | None, fields: Mapping[str, Any]
    ) -> Call[SensitivityResult]:
        return self._operation("sensitivity", request, fields)

    def _family(self, request: JSONLike | None, fields: Mapping[str, Any]) -> Call[FamilyResult]:
        return self._operation("family", request, fields)

    def _limits(self) -> Call[Limits]:
        return Call("GET", "/v1/limits", "limits", Limits)

    def _health(self) -> Call[Health]:
        return Call("GET", "/healthz", "health", Health)

    def _ready(self) -> Call[Health]:
        return Call("GET", "/readyz", "health", Health, accept=(503,))

    # -- skills -----------------------------------------------------------------------------------

    @staticmethod
    def _key_headers(key: str | None) -> tuple[dict[str, str], dict[str, str], bool]:
        if key == AUTO:
            key = uuid.uuid4().hex
        if key is None:
            return {}, {}, False
        return {"Idempotency-Key": key}, {"idempotency_key": key}, True

    def _create_skill(
        self,
        name: str,
        demonstrations: list[Any],
        defaults: JSONLike | None,
        description: str,
        idempotency_key: str | None,
    ) -> Call[Skill]:
        payload = {
            "name": name,
            "demonstrations": [_demo(d) for d in demonstrations],
            "defaults": to_wire(defaults) if defaults is not None else {},
            "description": description,
        }
        body = _model(SkillCreate, payload, self.validate)
        headers, params, idem = self._key_headers(idempotency_key)
        return Call("POST", "/v1/skills", "skills", Skill, body, params, headers, idem)

    def _list_skills(self, offset: int, limit: int) -> Call[SkillPage]:
        params = {"offset": str(offset), "limit": str(limit)}
        return Call("GET", "/v1/skills", "skills", SkillPage, None, params)

    def _get_skill(self, skill_id: str) -> Call[Skill]:
        return Call("GET", f"/v1/skills/{skill_id}", f"skills/{skill_id}", Skill)

    def _delete_skill(self, skill_id: str) -> Call[None]:
        return Call(
            "DELETE",
            f"/v1/skills/{skill_id}",
            f"skills/{skill_id}/delete",
            None,
            expect_empty=True,
        )

    def _add_demonstrations(self, skill_id: str, demonstrations: list[Any]) -> Call[dict]:
        data = [_demo(d) for d in demonstrations]
        if self.validate:
            try:
                _DEMOS.validate_python(data)
            except ValidationError as exc:
                raise InvalidInputError(validation_problem(exc)) from None
        import json

        return Call(
            "POST",
            f"/v1/skills/{skill_id}/demonstrations",
            f"skills/{skill_id}/demonstrations",
            TypeAdapter(dict),
            json.dumps(data).encode(),
            idempotent=False,
        )

    def _reproduce_skill(
        self,
        skill_id: str,
        parameters: JSONLike | None,
        fields: Mapping[str, Any],
        idempotency_key: str | None,
    ) -> Call[StoredReproduction]:
        body = _model(ProblemParameters, parameters, self.validate, **fields)
        headers, params, idem = self._key_headers(idempotency_key)
        return Call(
            "POST",
            f"/v1/skills/{skill_id}/reproduce",
            f"skills/{skill_id}/reproduce",
            StoredReproduction,
            body,
            params,
            headers,
            idem,
        )

    def _list_reproductions(self, skill_id: str, offset: int, limit: int) -> Call[ReproductionPage]:
        params = {"offset": str(offset), "limit": str(limit)}
        return Call(
            "GET",
            f"/v1/skills/{skill_id}/reproductions",
            f"skills/{skill_id}/reproductions",
            ReproductionPage,
            None,
            params,
        )

    def _get_reproduction(self, skill_id: str, reproduction_id: str) -> Call[StoredReproduction]:
        return Call(
            "GET",
            f"/v1/skills/{skill_id}/reproductions/{reproduction_id}",
            f"skills/{skill_id}/reproductions/{reproduction_id}",
            StoredReproduction,
        )

    # -- answers ----------------------------------------------------------------------------------

    @staticmethod
    def _answer(call: Call[T], status: int, body: bytes) -> T:
        """The typed result, or the exception for the problem document."""
        if status >= 400 and status not in call.accept:
            raise error_for(problem_from_bytes(status, body))
        if call.expect_empty:
            return None  # type: ignore[return-value]
        return call.decode(body)

    @staticmethod
    def _retryable_status(status: int, body: bytes) -> bool:
        if status in (502, 504):
            return True
        return status == 503 and b"timeout" not in body[:200]


def _demo(d: Any) -> Any:
    """A demonstration given as a model, a mapping or a bare (M, d) array."""
    if isinstance(d, BaseModel | Mapping):
        return to_wire(d)
    return {"points": to_wire(d)}


__all__ = ["AUTO", "ArrayLike", "BaseClient", "Call"]
