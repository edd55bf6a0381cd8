"""`Client` and `AsyncClient` against a real service, and their retry rules."""

from __future__ import annotations

import json
from typing import Any

import httpx
import numpy as np
import pytest
from service_support import ServiceProcess

import springline.client as sdk


@pytest.fixture
def client(sdk_service: ServiceProcess):
    with sdk.Client(sdk_service.url) as c:
        yield c


def test_numpy_in_and_typed_results_out(client: sdk.Client, problem: dict[str, Any]) -> None:
    problem["demonstrations"][0]["points"] = np.asarray(problem["demonstrations"][0]["points"])
    result = client.reproduce(problem)
    assert isinstance(result, sdk.Reproduction)
    path = sdk.as_array(result.reproduction)
    assert path.shape == (30, 3) and path.dtype == np.float64
    assert len(client.reproduce(problem, nodes=40, obstacles=[]).reproduction) == 40


def test_sensitivity_family_limits_health(client: sdk.Client, problem: dict[str, Any]) -> None:
    sweep = client.sensitivity(problem=problem, constraint="via", samples=4)
    assert isinstance(sweep, sdk.SensitivityResult) and len(sweep.samples) == 4
    fam = client.family(problem=problem, levels=[0.0, 1.0])
    assert len(fam.reproductions) == 2
    assert client.limits().max_nodes == 2000
    assert client.health().ready


def test_refusals_raise_the_tree(client: sdk.Client, problem: dict[str, Any]) -> None:
    problem["constraints"][1]["node"] = 99
    with pytest.raises(sdk.InvalidInputError) as local:
        client.reproduce(problem)
    raw = sdk.Client(client.base_url, validate=False)
    with pytest.raises(sdk.InvalidInputError) as remote:
        raw.reproduce(problem)
    assert remote.value.problem.errors[0].loc == ["constraints", 1, "node"]
    assert local.value.problem.errors[0].loc == remote.value.problem.errors[0].loc
    with pytest.raises(sdk.NotFoundError):
        client.get_skill("sk-none")
    raw.close()


def test_skills(client: sdk.Client, problem: dict[str, Any]) -> None:
    demo = np.asarray(problem["demonstrations"][0]["points"])
    skill = client.create_skill("reach", [demo], defaults={"nodes": 30})
    assert isinstance(skill, sdk.Skill) and skill.dim == 3
    assert client.add_demonstrations(skill.id, [sdk.demonstration(demo)])["demonstrations"] == 2
    stored = client.reproduce_skill(skill.id, constraints=problem["constraints"])
    assert isinstance(stored, sdk.StoredReproduction) and len(stored.result.reproduction) == 30
    key = "fixed-key-" + skill.id
    a = client.reproduce_skill(skill.id, idempotency_key=key)
    b = client.reproduce_skill(skill.id, idempotency_key=key)
    assert a.id == b.id
    assert client.list_reproductions(skill.id).total == 2
    assert client.get_reproduction(skill.id, a.id).id == a.id
    assert skill.id in {s.id for s in client.iter_skills(page_size=2)}
    client.delete_skill(skill.id)
    with pytest.raises(sdk.NotFoundError):
        client.get_skill(skill.id)


@pytest.mark.asyncio
async def test_async_client(sdk_service: ServiceProcess, problem: dict[str, Any]) -> None:
    import asyncio

    async with sdk.AsyncClient(sdk_service.url) as client:
        results = await asyncio.gather(*(client.reproduce(problem) for _ in range(8)))
        assert all(len(r.reproduction) == 30 for r in results)
        skill = await client.create_skill("async", [problem["demonstrations"][0]])
        assert (await client.get_skill(skill.id)).id == skill.id
        ids = [s.id async for s in client.iter_skills()]
        assert skill.id in ids
        with pytest.raises(sdk.NotFoundError):
            await client.delete_skill("sk-none")


LIMITS = {
    "max_nodes": 1, "max_dimensions": 1, "max_demonstrations": 1, "max_points": 2,
    "max_constraints": 0, "max_obstacles": 0, "max_samples": 2, "max_levels": 1,
    "max_body_bytes": 1024, "time_limit": 1.0,
}  # fmt: skip


class Flaky:
    """A transport that fails the first `failures` requests, then answers 201 `{}`-ish."""

    def __init__(self, failures: int, how: str = "connect") -> None:
        self.failures = failures
        self.how = how
        self.calls = 0

    def __call__(self, request: httpx.Request) -> httpx.Response:
        self.calls += 1
        if self.calls <= self.failures:
            if self.how == "connect":
                raise httpx.ConnectError("refused", request=request)
            if self.how == "read-timeout":
                raise httpx.ReadTimeout("slow", request=request)
            body = {"type": f"https://springline.dev/problems/{self.how}", "title": "x",
                    "status": 503}  # fmt: skip
            return httpx.Response(
                503, json=body, headers={"content-type": "application/problem+json"}
            )
        return httpx.Response(200, json=LIMITS)


def _client(handler: Flaky, **kw: Any) -> sdk.Client:
    return sdk.Client("http://svc", transport=httpx.MockTransport(handler), backoff=0, **kw)


def test_idempotent_calls_are_retried() -> None:
    flaky = Flaky(2)
    assert _client(flaky).limits().max_nodes == 1
    assert flaky.calls == 3
    overloaded = Flaky(1, "overloaded")
    _client(overloaded).limits()
    assert overloaded.calls == 2


def test_solver_timeouts_and_exhausted_retries_raise() -> None:
    timeout = Flaky(5, "timeout")
    with pytest.raises(sdk.SolverTimeoutError):
        _client(timeout).limits()
    assert timeout.calls == 1
    down = Flaky(10)
    with pytest.raises(sdk.ConnectError):
        _client(down, retries=2).limits()
    assert down.calls == 3
    slow = Flaky(10, "read-timeout")
    with pytest.raises(sdk.RequestTimeout):
        _client(slow, retries=0).limits()


def test_non_idempotent_calls_are_not_retried() -> None:
    flaky = Flaky(1)
    demo = {"points": [[0.0, 0.0], [1.0, 1.0]]}
    with pytest.raises(sdk.ConnectError):
        _client(flaky).create_skill("x", [demo], idempotency_key=None)
    assert flaky.calls == 1
    keyed = Flaky(1)
    with pytest.raises(Exception):  # noqa: B017 - the mock's answer is no Skill; the retry counts
        _client(keyed).create_skill("x", [demo])
    assert keyed.calls == 2


def test_idempotency_key_header_is_sent() -> None:
    seen: list[httpx.Request] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        return httpx.Response(404, json={"type": "x/not-found", "title": "t", "status": 404})

    c = sdk.Client("http://svc", transport=httpx.MockTransport(handler), token="tok")
    with pytest.raises(sdk.NotFoundError):
        c.reproduce_skill("sk1", idempotency_key="abc")
    assert seen[0].headers["Idempotency-Key"] == "abc"
    assert seen[0].headers["Authorization"] == "Bearer tok"
    assert json.loads(seen[0].content) == {}


def test_ready_returns_the_health_of_a_service_not_ready_yet() -> None:
    """`/readyz` answers 503 with a Health while starting: `ready()` returns it, unretried."""
    calls: list[str] = []
    starting = {"status": "starting", "ready": False, "instance": "i1", "version": "0"}

    def handler(request: httpx.Request) -> httpx.Response:
        calls.append(request.url.path)
        return httpx.Response(503, json=starting)

    c = sdk.Client("http://svc", transport=httpx.MockTransport(handler), backoff=0)
    state = c.ready()
    assert isinstance(state, sdk.Health) and not state.ready and state.status == "starting"
    assert calls == ["/readyz"]
