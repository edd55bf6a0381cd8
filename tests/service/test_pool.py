"""The solver pool: timeouts answer 503 and leak no work; /healthz stays up when saturated."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import pytest
from service_support import ServiceProcess, sample_problem


def _heavy() -> dict[str, Any]:
    """A family far too large to finish within the slow service's time limit."""
    problem = sample_problem(3000)
    problem["obstacles"] = problem["obstacles"] * 1 + [
        {"id": f"b{i}", "kind": "sphere", "center": [i / 40, -0.3, 0.0], "radius": 0.02}
        for i in range(40)
    ]
    return {"problem": problem, "levels": [i / 49 for i in range(50)]}


@pytest.fixture(scope="module")
def slow_service():
    with ServiceProcess(
        workers=2, time_limit=0.5, kill_grace=0.1, max_nodes=5000, zenoh=False
    ) as svc:
        yield svc


def _idle(url: str) -> dict[str, Any]:
    """Poll /healthz until the pool is idle and fully up again."""
    deadline = time.monotonic() + 60
    health = httpx.get(url + "/healthz").json()
    while time.monotonic() < deadline:
        health = httpx.get(url + "/healthz").json()
        pool = health["pool"]
        if pool["busy"] == 0 and health["ready"] and pool["up"] == pool["workers"]:
            break
        time.sleep(0.05)
    return health


def test_timeout_is_503_and_leaks_nothing(slow_service: ServiceProcess) -> None:
    url = slow_service.url
    r = httpx.post(url + "/v1/family", json=_heavy(), timeout=60)
    assert r.status_code == 503, r.text[:300]
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["type"].endswith("timeout")
    health = _idle(url)
    assert health["pool"]["busy"] == 0 and health["ready"]
    ok = httpx.post(url + "/v1/reproduce", json=sample_problem(20, confidence=False), timeout=60)
    assert ok.status_code == 200, ok.text


def test_healthz_answers_while_the_pool_is_saturated(slow_service: ServiceProcess) -> None:
    url = slow_service.url
    _idle(url)
    with ThreadPoolExecutor(4) as pool:
        heavy = [
            pool.submit(httpx.post, url + "/v1/family", json=_heavy(), timeout=120)
            for _ in range(4)
        ]
        saturated = None
        while not all(f.done() for f in heavy):
            health = httpx.get(url + "/healthz", timeout=30).json()
            if health["pool"]["busy"] == health["pool"]["workers"]:
                saturated = health
                break
        statuses = [f.result().status_code for f in heavy]
    assert saturated is not None, "the pool was never seen saturated"
    assert saturated["status"] == "ok"
    assert set(statuses) == {503}
    metrics = httpx.get(url + "/metrics").text
    assert "springline_workers_busy" in metrics
