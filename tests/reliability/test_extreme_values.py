"""Extreme finite numbers over the wire: a real service (uvicorn on loopback, solver workers)
answers every request carrying them with a result or a 4xx problem document, never a 5xx.

Hypothesis builds the requests from the README's example: single fields set to the edges of
the float range (1e308, 1e160 centres with 1e155 radii, 1e-300, subnormals, the wire's own
bounds and just past them), whole problems rescaled by extreme factors (mixed scales),
degenerate geometry (repeated points, zero radii, flat boxes, collinear samples), on every
operation that takes a problem, and on skills (created, extended, reproduced).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from hypothesis import HealthCheck, given, settings

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))

from extreme_values import README_EXAMPLE, requests
from service_support import ServiceProcess

SERVER_ERRORS_ALLOWED = {"overloaded", "timeout"}
"""503 is overload or a time limit (allowed by the issue's target); every other 5xx fails."""


@pytest.fixture(scope="module")
def service() -> Iterator[ServiceProcess]:
    """One service (2 workers, SQLite) for the whole module."""
    with ServiceProcess(workers=2, max_nodes=2000, time_limit=20.0) as svc:
        yield svc


@pytest.fixture(scope="module")
def client(service: ServiceProcess) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=service.url, timeout=60.0) as c:
        yield c


def _not_json(name: str) -> None:
    raise AssertionError(f"{name} is not JSON")


def check(response: httpx.Response) -> None:
    """A result, or a problem document whose status is the response's; no server error."""
    status = response.status_code
    if status < 400:
        if response.content:  # a result is valid JSON (no NaN, no Infinity); 204 is empty
            json.loads(response.content, parse_constant=_not_json)
        return
    assert response.headers["content-type"].startswith("application/problem+json"), response.text
    doc = response.json()
    assert doc["status"] == status
    if status >= 500:
        kind = doc["type"].rsplit("/", 1)[-1]
        assert status == 503 and kind in SERVER_ERRORS_ALLOWED, doc
    if status == 422:
        assert doc["errors"] or doc["type"].endswith("infeasible"), doc
        for item in doc["errors"]:
            assert isinstance(item["loc"], list) and item["msg"], doc


def send(client: httpx.Client, path: str, body: Any) -> httpx.Response:
    """POST a body exactly as serialised (Python's JSON writes 1e308 and 5e-324 as they are)."""
    content = json.dumps(body, allow_nan=False).encode()
    return client.post(path, content=content, headers={"content-type": "application/json"})


@settings(
    max_examples=160,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=True,
)
@given(request=requests())
def test_no_extreme_value_brings_a_server_error(
    client: httpx.Client, request: tuple[str, Any]
) -> None:
    path, body = request
    check(send(client, path, body))


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=True,
)
@given(request=requests(problems_only=True))
def test_skills_with_extreme_values(client: httpx.Client, request: tuple[str, Any]) -> None:
    """The same values as a skill's demonstrations and defaults, then reproduced."""
    _, body = request
    problem = body.get("problem", body)
    if not isinstance(problem, dict) or not isinstance(problem.get("demonstrations"), list):
        return
    defaults = {k: v for k, v in problem.items() if k != "demonstrations"}
    created = send(
        client,
        "/v1/skills",
        {"name": "extreme", "demonstrations": problem["demonstrations"], "defaults": defaults},
    )
    check(created)
    if created.status_code >= 400:
        return
    skill = created.json()["id"]
    check(send(client, f"/v1/skills/{skill}/demonstrations", problem["demonstrations"][:1]))
    check(send(client, f"/v1/skills/{skill}/reproduce", defaults))
    check(client.delete(f"/v1/skills/{skill}"))


def test_the_known_failures_are_refusals_naming_the_field(client: httpx.Client) -> None:
    """The issue's cases, each a 422 naming the offending field."""
    cases = [
        (("obstacles", 0, "center", 0), 1e160, ("obstacles", 0, "radius"), 1e155),
        (("constraints", 1, "center", 0), 1e308, ("constraints", 1, "center", 1), 1e308),
        (("demonstrations", 0, "points", 2, 0), 1e308, None, None),
        (("stretch",), 1e20, None, None),
        (("constraints", 1, "center", 0), 1e50, None, None),
    ]
    for path, value, path2, value2 in cases:
        body = json.loads(json.dumps(README_EXAMPLE))
        for p, v in ((path, value), (path2, value2)):
            if p is not None:
                target = body
                for key in p[:-1]:
                    target = target[key]
                target[p[-1]] = v
        response = send(client, "/v1/reproduce", body)
        check(response)
        assert response.status_code == 422, response.text
        assert list(path) in [e["loc"] for e in response.json()["errors"]]


def test_values_at_the_bounds_are_solved_or_refused_cleanly(client: httpx.Client) -> None:
    """The largest accepted magnitudes at once (coordinates 1e6, stretch and bend 1e6,
    weights 1e-6 and 1e6) solve to a certified answer in the problem's own units."""
    big = json.loads(json.dumps(README_EXAMPLE))
    k = 4.5e5
    for demo in big["demonstrations"]:
        demo["points"] = [[k * x for x in row] for row in demo["points"]]
    for c in big["constraints"]:
        c["center"] = [k * x for x in c["center"]]
        c["radius"] = k * c.get("radius", 0.0)
    big["obstacles"][0]["center"] = [k * x for x in big["obstacles"][0]["center"]]
    big["obstacles"][0]["radius"] *= k
    big.update(stretch=1e6, bend=1e6, normalize=False)
    big["demonstrations"][0]["weight"] = 1e-6
    response = send(client, "/v1/reproduce", big)
    check(response)
    assert response.status_code == 200, response.text
    rep = response.json()
    assert rep["solver"]["kkt_residual"] <= 1e-8
    assert all(math.isfinite(x) for row in rep["reproduction"] for x in row)
    assert rep["reproduction"][0] == pytest.approx([0.0, 0.0], abs=1e-9 * k)
