"""REST against a real service process (uvicorn on a free loopback port)."""

from __future__ import annotations

import json
import socket
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import pytest
from service_support import ServiceProcess, sample_problem

from springline.schemas import FamilyResult, ProblemDocument, Reproduction, SensitivityResult
from springline.service.app import run_operation
from springline.service.http import examples

PROBLEM_JSON = "application/problem+json"


def _problem(response: httpx.Response, status: int) -> ProblemDocument:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith(PROBLEM_JSON)
    return ProblemDocument.model_validate_json(response.content)


def _without_timings(doc: dict[str, Any]) -> dict[str, Any]:
    doc = dict(doc)
    doc.pop("solver", None)
    return doc


@pytest.fixture
def http(service: ServiceProcess):
    with httpx.Client(base_url=service.url, timeout=60) as client:
        yield client


def test_reproduce(http: httpx.Client, problem: dict[str, Any]) -> None:
    r = http.post("/v1/reproduce", json=problem)
    assert r.status_code == 200, r.text
    result = Reproduction.model_validate_json(r.content)
    assert len(result.reproduction) == 100
    assert {c.id for c in result.constraints} >= {"start", "via", "goal"}


def test_same_bytes_as_the_application_layer(http: httpx.Client, problem: dict[str, Any]) -> None:
    remote = http.post("/v1/reproduce", json=problem).json()
    local = json.loads(run_operation("reproduce", problem))
    assert _without_timings(remote) == _without_timings(local)


def test_sensitivity_and_family(http: httpx.Client, small_problem: dict[str, Any]) -> None:
    r = http.post(
        "/v1/sensitivity", json={"problem": small_problem, "constraint": "via", "samples": 5}
    )
    assert r.status_code == 200, r.text
    sweep = SensitivityResult.model_validate_json(r.content)
    assert len(sweep.samples) == 5
    r = http.post("/v1/family", json={"problem": small_problem, "levels": [0.0, 1.0]})
    assert r.status_code == 200, r.text
    assert len(FamilyResult.model_validate_json(r.content).reproductions) == 2


def test_openapi_examples_are_accepted(http: httpx.Client) -> None:
    for path, body in (
        ("/v1/reproduce", examples.PROBLEM),
        ("/v1/sensitivity", examples.SENSITIVITY),
        ("/v1/family", examples.FAMILY),
    ):
        assert http.post(path, json=body).status_code == 200, path


@pytest.mark.parametrize(
    ("body", "loc"),
    [
        (b"{oops", []),
        (b"[]", []),
        (b'{"demonstrations": [{"points": [[0, 0], [1]]}]}', ["demonstrations", 0, "points", 1]),
        (
            b'{"demonstrations": [{"points": [[0, NaN], [1, 1]]}]}',
            ["demonstrations", 0, "points", 0, 1],
        ),
        (b'{"demonstrations": [{"points": [[0, 0], [1, 1]]}], "nodes": 1}', ["nodes"]),
    ],
)
def test_invalid_input_is_a_located_problem(http: httpx.Client, body: bytes, loc: list) -> None:
    doc = _problem(http.post("/v1/reproduce", content=body), 422)
    assert doc.type.endswith("invalid-input")
    if loc:
        assert any(e.loc[: len(loc)] == loc for e in doc.errors), doc


def test_node_out_of_range(http: httpx.Client, small_problem: dict[str, Any]) -> None:
    small_problem["constraints"][1]["node"] = 99
    doc = _problem(http.post("/v1/reproduce", json=small_problem), 422)
    assert doc.errors[0].loc == ["constraints", 1, "node"]


def test_limits_and_oversized_requests(http: httpx.Client) -> None:
    limits = http.get("/v1/limits").json()
    assert limits["max_nodes"] == 2000 and limits["max_body_bytes"] == 2_000_000
    doc = _problem(http.post("/v1/reproduce", json=sample_problem(10) | {"nodes": 2001}), 422)
    assert doc.errors[0].loc == ["nodes"]
    _problem(http.post("/v1/reproduce", content=b" " * 2_000_001), 413)


def test_streamed_body_past_the_limit(http: httpx.Client) -> None:
    def chunks():
        for _ in range(30):
            yield b" " * 100_000

    _problem(http.post("/v1/reproduce", content=chunks()), 413)


def _read_response(sock: socket.socket, buf: bytearray) -> tuple[int, dict[str, str], bytes]:
    """One HTTP/1.1 response off a raw socket (by its Content-Length); the rest stays."""
    while b"\r\n\r\n" not in buf:
        chunk = sock.recv(65536)
        assert chunk, "connection closed mid-response"
        buf += chunk
    head, _, _ = bytes(buf).partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = dict(line.lower().split(": ", 1) for line in lines[1:])
    size = len(head) + 4 + int(headers["content-length"])
    while len(buf) < size:
        chunk = sock.recv(65536)
        assert chunk, "connection closed mid-body"
        buf += chunk
    body = bytes(buf[len(head) + 4 : size])
    del buf[:size]
    return int(lines[0].split()[1]), headers, body


def test_pipelined_responses_arrive_whole_and_in_order(
    service: ServiceProcess, small_problem: dict[str, Any]
) -> None:
    """Three requests sent in one piece on a keep-alive socket get three whole responses,
    in order."""
    host, port = service.url.removeprefix("http://").split(":")
    body = json.dumps(small_problem).encode()
    post = (
        b"POST /v1/reproduce HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
        b"Content-Length: %d\r\n\r\n%s" % (len(body), body)
    )
    bad = b"POST /v1/reproduce HTTP/1.1\r\nHost: t\r\nContent-Length: 2\r\n\r\n{}"
    health = b"GET /healthz HTTP/1.1\r\nHost: t\r\n\r\n"
    with socket.create_connection((host, int(port)), timeout=60) as sock:
        sock.sendall(post + bad + health)
        buf = bytearray()
        first, second, third = (_read_response(sock, buf) for _ in range(3))
        assert not buf
    expected = json.loads(run_operation("reproduce", small_problem))
    assert first[0] == 200 and _without_timings(json.loads(first[2])) == _without_timings(expected)
    assert second[0] == 422 and second[1]["content-type"].startswith(PROBLEM_JSON)
    assert third[0] == 200 and json.loads(third[2])["status"] == "ok"


def test_unknown_route_and_method(http: httpx.Client) -> None:
    _problem(http.get("/v1/nowhere"), 404)
    _problem(http.get("/v1/reproduce"), 405)
    _problem(http.get("/v1/skills", params={"limit": "many"}), 422)


def test_health_ready_metrics(http: httpx.Client, small_problem: dict[str, Any]) -> None:
    http.post("/v1/reproduce", json=small_problem)
    health = http.get("/healthz").json()
    assert health["status"] == "ok" and health["pool"]["workers"] == 2
    assert http.get("/readyz").json()["ready"] is True
    text = http.get("/metrics").text
    for name in (
        "springline_requests_total",
        "springline_request_seconds_bucket",
        "springline_solve_seconds_count",
        "springline_queue_depth",
    ):
        assert name in text
    assert 'route="POST /v1/reproduce"' in text
    # the front end's own event loop is watched: its lag timer has run
    count = next(
        float(line.rsplit(" ", 1)[1])
        for line in text.splitlines()
        if line.startswith("springline_event_loop_lag_seconds_count")
    )
    assert count >= 1


def test_fifty_concurrent_clients(service: ServiceProcess, small_problem: dict[str, Any]) -> None:
    small_problem["confidence"] = False

    def one(i: int) -> int:
        with httpx.Client(base_url=service.url, timeout=120) as c:
            statuses = [c.post("/v1/reproduce", json=small_problem).status_code for _ in range(3)]
            statuses.append(c.get("/healthz").status_code)
            return max(statuses)

    with ThreadPoolExecutor(50) as pool:
        assert set(pool.map(one, range(50))) == {200}


def test_openapi_has_every_route_with_examples(http: httpx.Client) -> None:
    doc = http.get("/openapi.json").json()
    paths = doc["paths"]
    for path in (
        "/v1/reproduce",
        "/v1/sensitivity",
        "/v1/family",
        "/v1/limits",
        "/v1/skills",
        "/v1/skills/{skill_id}",
        "/v1/skills/{skill_id}/reproduce",
        "/v1/skills/{skill_id}/reproductions",
        "/healthz",
        "/readyz",
        "/metrics",
    ):
        assert path in paths, path
    for path, item in paths.items():
        for method, op in item.items():
            body = op.get("requestBody")
            if body:
                assert "example" in body["content"]["application/json"], (method, path)
    assert "Problem" in doc["components"]["schemas"]


def test_examples_match_the_models() -> None:
    from springline.schemas import FamilyRequest, Problem, SensitivityRequest
    from springline.schemas.service import (
        Health,
        Limits,
        ReproductionPage,
        Skill,
        SkillCreate,
        SkillPage,
        StoredReproduction,
    )

    pairs = [
        (Problem, examples.PROBLEM),
        (SensitivityRequest, examples.SENSITIVITY),
        (FamilyRequest, examples.FAMILY),
        (SkillCreate, examples.SKILL),
        (Reproduction, examples.REPRODUCTION),
        (SensitivityResult, examples.SENSITIVITY_RESULT),
        (FamilyResult, examples.FAMILY_RESULT),
        (Limits, examples.LIMITS),
        (Health, examples.HEALTH),
        (Skill, examples.SKILL_RESULT),
        (SkillPage, examples.SKILL_PAGE),
        (StoredReproduction, examples.STORED),
        (ReproductionPage, examples.REPRODUCTION_PAGE),
        (ProblemDocument, examples.INVALID),
        (ProblemDocument, examples.INFEASIBLE),
        (ProblemDocument, examples.TIMEOUT),
    ]
    for model, example in pairs:
        model.model_validate(example)


def test_cli_answers_as_rest(http: httpx.Client, small_problem: dict[str, Any]) -> None:
    import subprocess
    import sys

    payload = json.dumps(small_problem)
    done = subprocess.run(
        [sys.executable, "-m", "springline.cli", "solve", "-"],
        input=payload,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert done.returncode == 0, done.stderr
    over_http = http.post("/v1/reproduce", content=payload).json()
    assert _without_timings(json.loads(done.stdout)) == _without_timings(over_http)
