"""The smaller refusals of issue 14, each as the client sees it: a clear 4xx problem document
where a 500 (or a silent acceptance) used to be."""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import zenoh
from pydantic import ValidationError
from service_support import ServiceProcess, metric, open_session, sample_problem

from springline.schemas.robot import ExecuteRequest
from springline.service.http import examples


@pytest.fixture
def http(service: ServiceProcess) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=service.url, timeout=60) as client:
        yield client


@pytest.fixture(scope="module")
def session(service: ServiceProcess) -> Iterator[zenoh.Session]:
    s = open_session(service)
    yield s
    s.close()


def _problem(r: httpx.Response, status: int) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    return r.json()


def _skill(http: httpx.Client) -> str:
    r = http.post("/v1/skills", json=examples.SKILL)
    assert r.status_code == 201, r.text
    return r.json()["id"]


def test_an_empty_list_of_demonstrations_is_422(http: httpx.Client) -> None:
    sid = _skill(http)
    doc = _problem(http.post(f"/v1/skills/{sid}/demonstrations", json=[]), 422)
    assert doc["errors"][0]["loc"] == ["body"]
    assert len(http.get(f"/v1/skills/{sid}").json()["demonstrations"]) == 1


def test_a_huge_zenoh_offset_is_422(session: zenoh.Session) -> None:
    for key in ("springline/v1/skills", "springline/v1/skills/sknone/reproductions"):
        selector = zenoh.Selector(key, {"offset": "99999999999999999999999"})
        (reply,) = list(session.get(selector, timeout=30))
        assert reply.err is not None
        doc = json.loads(reply.err.payload.to_bytes())
        assert doc["status"] == 422 and doc["errors"][0]["loc"] == ["parameters", "offset"]


def test_a_huge_rest_offset_is_422(http: httpx.Client) -> None:
    doc = _problem(http.get("/v1/skills", params={"offset": 10**23}), 422)
    assert doc["errors"][0]["loc"][-1] == "offset"


@pytest.mark.parametrize(
    "ref", [{"skill": "a/b/c", "reproduction_id": "rp1"}, {"skill": "sk1", "reproduction_id": "$*"}]
)
def test_stored_references_are_safe_key_chunks(ref: dict[str, str]) -> None:
    with pytest.raises(ValidationError) as err:
        ExecuteRequest.model_validate({"reproduction": ref})
    bad = next(k for k, v in ref.items() if not v.replace("_", "").replace("-", "").isalnum())
    assert any(e["loc"][-1] == bad for e in err.value.errors())


CONSTRAINT = ["defaults", "constraints", 0]


@pytest.mark.parametrize(
    ("defaults", "loc"),
    [
        ({"nodes": -1}, ["defaults", "nodes"]),
        ({"nodes": 2}, ["defaults", "nodes"]),
        ({"nodes": 100_000}, ["defaults", "nodes"]),  # past max_nodes (2000 here)
        ({"constraints": [{"node": 0, "center": [0, 0]}]}, [*CONSTRAINT, "center"]),
        ({"constraints": [{"node": 50, "center": [0, 0, 0]}]}, [*CONSTRAINT, "node"]),
    ],
)  # fmt: skip
def test_skill_defaults_are_validated_against_the_skill(
    http: httpx.Client, defaults: dict[str, Any], loc: list[Any]
) -> None:
    before = http.get("/v1/skills").json()["total"]
    doc = _problem(http.post("/v1/skills", json={**examples.SKILL, "defaults": defaults}), 422)
    assert doc["errors"][0]["loc"] == loc, doc
    assert http.get("/v1/skills").json()["total"] == before


def test_an_idempotency_key_retried_after_delete_creates_anew(http: httpx.Client) -> None:
    key = {"Idempotency-Key": "after-delete-1"}
    first = http.post("/v1/skills", json=examples.SKILL, headers=key)
    assert first.status_code == 201
    sid = first.json()["id"]
    assert http.post("/v1/skills", json=examples.SKILL, headers=key).json()["id"] == sid
    assert http.delete(f"/v1/skills/{sid}").status_code == 204
    again = http.post("/v1/skills", json=examples.SKILL, headers=key)
    assert again.status_code == 201 and again.json()["id"] != sid
    assert http.get(f"/v1/skills/{again.json()['id']}").status_code == 200


@pytest.mark.parametrize("nodes", ["20", 20.0, True])
def test_numbers_are_not_coerced(http: httpx.Client, nodes: Any) -> None:
    problem = {**sample_problem(20, confidence=False), "nodes": nodes}
    doc = _problem(http.post("/v1/reproduce", json=problem), 422)
    assert doc["errors"][0]["loc"][0] == "nodes"
    doc = _problem(
        http.post("/v1/skills", json={**examples.SKILL, "defaults": {"nodes": nodes}}), 422
    )
    assert doc["errors"][0]["loc"][:2] == ["defaults", "nodes"]
    sid = _skill(http)
    doc = _problem(http.post(f"/v1/skills/{sid}/reproduce", json={"nodes": nodes}), 422)
    assert doc["errors"][0]["loc"][0] == "nodes"
    weight = {**examples.DEMO, "weight": "2"}
    _problem(http.post(f"/v1/skills/{sid}/demonstrations", json=weight), 422)


def test_a_trailing_slash_is_not_redirected_to_the_callers_host(service: ServiceProcess) -> None:
    with socket.create_connection(("127.0.0.1", service.port), timeout=30) as s:
        s.sendall(b"GET /v1/limits/ HTTP/1.1\r\nHost: evil.example\r\nConnection: close\r\n\r\n")
        answer = b""
        while chunk := s.recv(65536):
            answer += chunk
    head = answer.split(b"\r\n\r\n", 1)[0].lower()
    assert head.startswith(b"http/1.1 404")
    assert b"evil.example" not in answer and b"location:" not in head


def test_head_healthz(http: httpx.Client) -> None:
    for path in ("/healthz", "/readyz"):
        r = http.head(path)
        assert r.status_code == 200 and r.content == b""
        assert r.headers["content-type"].startswith("application/json")


def test_a_worker_past_its_memory_bound_is_replaced() -> None:
    """A worker whose resident size stays past `worker_max_rss` after an answer (here 32 MiB:
    below a warm worker's own size) is replaced, and every request is still answered."""
    with ServiceProcess(workers=1, worker_max_rss=32, zenoh=False) as svc:
        body = sample_problem(200, confidence=False)
        for _ in range(3):
            assert httpx.post(svc.url + "/v1/reproduce", json=body, timeout=60).status_code == 200
        assert metric(svc.url, "springline_workers_replaced", reason="recycled") == 3
        assert metric(svc.url, "springline_workers_replaced", reason="killed") == 0


def test_a_worker_within_its_memory_bound_is_kept(service: ServiceProcess) -> None:
    body = sample_problem(200, confidence=False)
    before = metric(service.url, "springline_workers_replaced", reason="recycled")
    for _ in range(3):
        assert httpx.post(service.url + "/v1/reproduce", json=body, timeout=60).status_code == 200
    assert metric(service.url, "springline_workers_replaced", reason="recycled") == before
