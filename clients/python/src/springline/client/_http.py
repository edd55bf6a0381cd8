"""`Client` and `AsyncClient`: the same calls over HTTP, blocking or awaitable."""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Iterator, Sequence
from typing import Any, TypeVar

import httpx

from springline.schemas import FamilyResult, Reproduction, SensitivityResult
from springline.schemas.service import (
    Health,
    Limits,
    ReproductionPage,
    Skill,
    SkillPage,
    SkillSummary,
    StoredReproduction,
)

from ._base import AUTO, BaseClient, Call
from ._exceptions import ConnectError, RequestTimeout, TransportError
from ._instances import Attempts, Rotation
from ._types import JSONLike

T = TypeVar("T")

DEFAULT_URL = "http://127.0.0.1:8700"


class _HTTPBase(BaseClient):
    """HTTP configuration shared by the sync and async clients.

    `base_url` is one URL or several (instances of one service sharing a store): calls go
    round robin over them, and to the next one when an instance does not answer
    (`_instances.py` says which calls are retried where).
    """

    def __init__(
        self,
        base_url: str | Sequence[str] = DEFAULT_URL,
        *,
        token: str | None = None,
        timeout: float = 60.0,
        retries: int = 2,
        backoff: float = 0.1,
        validate: bool = True,
        headers: dict[str, str] | None = None,
    ) -> None:
        super().__init__(timeout=timeout, retries=retries, validate=validate)
        urls = [base_url] if isinstance(base_url, str) else list(base_url)
        if not urls:
            raise ValueError("base_url: at least one URL")
        self.base_urls = [u.rstrip("/") for u in urls]
        self.base_url = self.base_urls[0]
        self.instances = Rotation(self.base_urls)
        self.backoff = backoff
        self.headers = {"Accept": "application/json, application/problem+json", **(headers or {})}
        if token is not None:
            self.headers["Authorization"] = f"Bearer {token}"

    def _request_kwargs(self, call: Call[Any], base: str) -> dict[str, Any]:
        headers = dict(call.headers)
        if call.body is not None:
            headers["Content-Type"] = "application/json"
        return {
            "method": call.method,
            "url": base + call.path,
            "content": call.body,
            "params": call.params or None,
            "headers": headers,
        }

    def _attempts(self, call: Call[Any]) -> Attempts:
        return Attempts(
            self.instances, retries=self.retries, idempotent=call.idempotent, backoff=self.backoff
        )

    def _after_error(self, attempts: Attempts, base: str, exc: httpx.HTTPError) -> float | None:
        """The wait before the next try after a transport error, None to raise it."""
        if isinstance(exc, httpx.ConnectError | httpx.ConnectTimeout):
            return attempts.after_unsent(base)  # nothing was sent
        if not _may_retry(exc):
            return None
        return attempts.after_failure(base)

    def _after_status(
        self, call: Call[Any], attempts: Attempts, base: str, response: httpx.Response
    ) -> float | None:
        """The wait before the next try after a retryable answer, None to return it."""
        status = response.status_code
        if status in call.accept or not self._retryable_status(status, response.content):
            attempts.rotation.answered(base)
            return None
        return attempts.after_failure(base, down=False)


def _transport_error(exc: httpx.HTTPError) -> TransportError:
    if isinstance(exc, httpx.TimeoutException):
        return RequestTimeout(str(exc) or "timed out")
    if isinstance(exc, httpx.ConnectError | httpx.RemoteProtocolError):
        return ConnectError(str(exc) or "connection failed")
    return TransportError(str(exc) or type(exc).__name__)


def _may_retry(exc: httpx.HTTPError) -> bool:
    """Connection failures (the request may not have arrived) and timeouts before a response."""
    return isinstance(exc, httpx.TransportError)


class Client(_HTTPBase):
    """Blocking HTTP client: `with Client(url) as c: c.reproduce(problem)`."""

    def __init__(self, base_url: str | Sequence[str] = DEFAULT_URL, **options: Any) -> None:
        transport = options.pop("transport", None)
        super().__init__(base_url, **options)
        self._http = httpx.Client(headers=self.headers, timeout=self.timeout, transport=transport)

    def close(self) -> None:
        """Close the connection pool."""
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _send(self, call: Call[T]) -> T:
        attempts = self._attempts(call)
        while True:
            base = attempts.next()
            try:
                response = self._http.request(**self._request_kwargs(call, base))
            except httpx.HTTPError as exc:
                wait = self._after_error(attempts, base, exc)
                if wait is None:
                    raise _transport_error(exc) from exc
            else:
                wait = self._after_status(call, attempts, base, response)
                if wait is None:
                    return self._answer(call, response.status_code, response.content)
            time.sleep(wait)

    # -- operations -------------------------------------------------------------------------------

    def reproduce(self, problem: JSONLike | None = None, **fields: Any) -> Reproduction:
        """Solve a Problem (a model or a mapping; numpy arrays allowed; `fields` override)."""
        return self._send(self._reproduce(problem, fields))

    def sensitivity(self, request: JSONLike | None = None, **fields: Any) -> SensitivityResult:
        """Sweep one constraint's perturbation: `sensitivity(problem=..., constraint="via")`."""
        return self._send(self._sensitivity(request, fields))

    def family(self, request: JSONLike | None = None, **fields: Any) -> FamilyResult:
        """Reproductions at several confidence levels: `family(problem=..., levels=[0, 1])`."""
        return self._send(self._family(request, fields))

    def limits(self) -> Limits:
        """The limits the service enforces."""
        return self._send(self._limits())

    def health(self) -> Health:
        """The service's `/healthz`."""
        return self._send(self._health())

    def ready(self) -> Health:
        """The service's `/readyz`: `ready` also checks the store (never raises for 503)."""
        return self._send(self._ready())

    # -- skills -----------------------------------------------------------------------------------

    def create_skill(
        self,
        name: str,
        demonstrations: list[Any],
        defaults: JSONLike | None = None,
        *,
        description: str = "",
        idempotency_key: str | None = AUTO,
    ) -> Skill:
        """Store a skill; demonstrations are models, mappings or (M, d) arrays."""
        return self._send(
            self._create_skill(name, demonstrations, defaults, description, idempotency_key)
        )

    def list_skills(self, offset: int = 0, limit: int = 50) -> SkillPage:
        """One page of skills, newest first."""
        return self._send(self._list_skills(offset, limit))

    def iter_skills(self, page_size: int = 100) -> Iterator[SkillSummary]:
        """Every skill, page by page."""
        offset: int | None = 0
        while offset is not None:
            page = self.list_skills(offset, page_size)
            yield from page.items
            offset = page.next_offset

    def get_skill(self, skill_id: str) -> Skill:
        """One skill with its demonstrations."""
        return self._send(self._get_skill(skill_id))

    def delete_skill(self, skill_id: str) -> None:
        """Delete a skill with everything stored with it."""
        return self._send(self._delete_skill(skill_id))

    def add_demonstrations(self, skill_id: str, demonstrations: list[Any]) -> dict[str, Any]:
        """Append demonstrations; `{"id", "demonstrations": new count}`."""
        return self._send(self._add_demonstrations(skill_id, demonstrations))

    def reproduce_skill(
        self,
        skill_id: str,
        parameters: JSONLike | None = None,
        *,
        idempotency_key: str | None = AUTO,
        **fields: Any,
    ) -> StoredReproduction:
        """Reproduce a skill (parameters override its defaults); the stored reproduction."""
        return self._send(self._reproduce_skill(skill_id, parameters, fields, idempotency_key))

    def list_reproductions(
        self, skill_id: str, offset: int = 0, limit: int = 20
    ) -> ReproductionPage:
        """One page of a skill's reproductions, newest first."""
        return self._send(self._list_reproductions(skill_id, offset, limit))

    def get_reproduction(self, skill_id: str, reproduction_id: str) -> StoredReproduction:
        """One stored reproduction."""
        return self._send(self._get_reproduction(skill_id, reproduction_id))


class AsyncClient(_HTTPBase):
    """Awaitable HTTP client: `async with AsyncClient(url) as c: await c.reproduce(problem)`."""

    def __init__(self, base_url: str | Sequence[str] = DEFAULT_URL, **options: Any) -> None:
        transport = options.pop("transport", None)
        super().__init__(base_url, **options)
        self._http = httpx.AsyncClient(
            headers=self.headers, timeout=self.timeout, transport=transport
        )

    async def aclose(self) -> None:
        """Close the connection pool."""
        await self._http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def _send(self, call: Call[T]) -> T:
        attempts = self._attempts(call)
        while True:
            base = attempts.next()
            try:
                response = await self._http.request(**self._request_kwargs(call, base))
            except httpx.HTTPError as exc:
                wait = self._after_error(attempts, base, exc)
                if wait is None:
                    raise _transport_error(exc) from exc
            else:
                wait = self._after_status(call, attempts, base, response)
                if wait is None:
                    return self._answer(call, response.status_code, response.content)
            await asyncio.sleep(wait)

    async def reproduce(self, problem: JSONLike | None = None, **fields: Any) -> Reproduction:
        """Solve a Problem."""
        return await self._send(self._reproduce(problem, fields))

    async def sensitivity(
        self, request: JSONLike | None = None, **fields: Any
    ) -> SensitivityResult:
        """Sweep one constraint's perturbation."""
        return await self._send(self._sensitivity(request, fields))

    async def family(self, request: JSONLike | None = None, **fields: Any) -> FamilyResult:
        """Reproductions at several obstacle confidence levels."""
        return await self._send(self._family(request, fields))

    async def limits(self) -> Limits:
        """The limits the service enforces."""
        return await self._send(self._limits())

    async def health(self) -> Health:
        """The service's `/healthz`."""
        return await self._send(self._health())

    async def ready(self) -> Health:
        """The service's `/readyz`: `ready` also checks the store (never raises for 503)."""
        return await self._send(self._ready())

    async def create_skill(
        self,
        name: str,
        demonstrations: list[Any],
        defaults: JSONLike | None = None,
        *,
        description: str = "",
        idempotency_key: str | None = AUTO,
    ) -> Skill:
        """Store a skill."""
        return await self._send(
            self._create_skill(name, demonstrations, defaults, description, idempotency_key)
        )

    async def list_skills(self, offset: int = 0, limit: int = 50) -> SkillPage:
        """One page of skills, newest first."""
        return await self._send(self._list_skills(offset, limit))

    async def iter_skills(self, page_size: int = 100) -> AsyncIterator[SkillSummary]:
        """Every skill, page by page."""
        offset: int | None = 0
        while offset is not None:
            page = await self.list_skills(offset, page_size)
            for item in page.items:
                yield item
            offset = page.next_offset

    async def get_skill(self, skill_id: str) -> Skill:
        """One skill with its demonstrations."""
        return await self._send(self._get_skill(skill_id))

    async def delete_skill(self, skill_id: str) -> None:
        """Delete a skill."""
        return await self._send(self._delete_skill(skill_id))

    async def add_demonstrations(self, skill_id: str, demonstrations: list[Any]) -> dict[str, Any]:
        """Append demonstrations."""
        return await self._send(self._add_demonstrations(skill_id, demonstrations))

    async def reproduce_skill(
        self,
        skill_id: str,
        parameters: JSONLike | None = None,
        *,
        idempotency_key: str | None = AUTO,
        **fields: Any,
    ) -> StoredReproduction:
        """Reproduce a skill and store the result."""
        return await self._send(
            self._reproduce_skill(skill_id, parameters, fields, idempotency_key)
        )

    async def list_reproductions(
        self, skill_id: str, offset: int = 0, limit: int = 20
    ) -> ReproductionPage:
        """One page of a skill's reproductions."""
        return await self._send(self._list_reproductions(skill_id, offset, limit))

    async def get_reproduction(self, skill_id: str, reproduction_id: str) -> StoredReproduction:
        """One stored reproduction."""
        return await self._send(self._get_reproduction(skill_id, reproduction_id))
