"""The zenoh front end with real sessions (peer mode, no multicast, explicit loopback endpoints)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import zenoh
from service_support import ServiceProcess

from springline.service.http import examples


def _config(endpoint: str) -> zenoh.Config:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    cfg.insert_json5("listen/endpoints", "[]")
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    return cfg


@pytest.fixture(scope="module")
def session(service: ServiceProcess) -> Iterator[zenoh.Session]:
    s = zenoh.open(_config(service.zenoh_endpoint))
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        if list(s.liveliness().get("springline/v1/alive/service/*", timeout=1)):
            break
        time.sleep(0.05)
    yield s
    s.close()


def query(
    s: zenoh.Session, key: str, payload: Any = None, **params: str
) -> tuple[bool, dict[str, Any], str]:
    """(ok, decoded JSON, encoding) of the only reply."""
    body = None if payload is None else json.dumps(payload).encode()
    selector = zenoh.Selector(key, params) if params else key
    replies = list(s.get(selector, payload=body, timeout=60))
    assert len(replies) == 1, replies
    r = replies[0]
    if r.ok is not None:
        return True, json.loads(r.ok.payload.to_bytes()), str(r.ok.encoding)
    return False, json.loads(r.err.payload.to_bytes()), str(r.err.encoding)


def _without_timings(doc: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in doc.items() if k != "solver"}


def test_reproduce_same_as_rest(
    session: zenoh.Session, service: ServiceProcess, problem: dict[str, Any]
) -> None:
    ok, over_zenoh, encoding = query(session, "springline/v1/reproduce", problem)
    assert ok and encoding.startswith("application/json")
    over_http = httpx.post(service.url + "/v1/reproduce", json=problem, timeout=60).json()
    assert _without_timings(over_zenoh) == _without_timings(over_http)


def test_sensitivity_and_family(session: zenoh.Session, small_problem: dict[str, Any]) -> None:
    ok, sweep, _ = query(
        session,
        "springline/v1/sensitivity",
        {"problem": small_problem, "constraint": "via", "samples": 4},
    )
    assert ok and len(sweep["samples"]) == 4
    ok, fam, _ = query(
        session, "springline/v1/family", {"problem": small_problem, "levels": [0, 1]}
    )
    assert ok and len(fam["reproductions"]) == 2


def test_errors_are_reply_err_problem_documents(
    session: zenoh.Session, small_problem: dict[str, Any]
) -> None:
    small_problem["constraints"][1]["node"] = 500
    ok, doc, encoding = query(session, "springline/v1/reproduce", small_problem)
    assert not ok and encoding.startswith("application/problem+json")
    assert doc["status"] == 422 and doc["errors"][0]["loc"] == ["constraints", 1, "node"]
    ok, doc, _ = query(session, "springline/v1/reproduce")
    assert not ok and doc["status"] == 422


def test_instance_keys_and_liveliness(session: zenoh.Session, small_problem: dict) -> None:
    tokens = [str(r.ok.key_expr) for r in session.liveliness().get("springline/v1/alive/**")]
    assert len(tokens) == 1 and tokens[0].startswith("springline/v1/alive/service/")
    instance = tokens[0].rsplit("/", 1)[-1]
    ok, result, _ = query(session, f"springline/v1/instances/{instance}/reproduce", small_problem)
    assert ok and len(result["reproduction"]) == 20
    ok, health, _ = query(session, "springline/v1/health")
    assert ok and health["instance"] == instance
    ok, limits, _ = query(session, "springline/v1/limits")
    assert ok and limits["max_nodes"] == 2000


def test_skills_over_zenoh(session: zenoh.Session, service: ServiceProcess) -> None:
    ok, skill, _ = query(session, "springline/v1/skills", examples.SKILL, idempotency_key="zk1")
    assert ok
    ok, again, _ = query(session, "springline/v1/skills", examples.SKILL, idempotency_key="zk1")
    assert again["id"] == skill["id"]
    sid = skill["id"]
    ok, got, _ = query(session, f"springline/v1/skills/{sid}")
    assert ok and got["name"] == "wipe"
    ok, page, _ = query(session, "springline/v1/skills", limit="1")
    assert ok and len(page["items"]) == 1
    ok, stored, _ = query(session, f"springline/v1/skills/{sid}/reproduce", {})
    assert ok and stored["skill_id"] == sid
    ok, reps, _ = query(session, f"springline/v1/skills/{sid}/reproductions")
    assert ok and reps["total"] == 1
    assert httpx.get(f"{service.url}/v1/skills/{sid}").json()["reproductions"] == 1
    ok, doc, _ = query(session, "springline/v1/skills", limit="lots")
    assert not ok and doc["errors"][0]["loc"] == ["parameters", "limit"]
    ok, gone, _ = query(session, f"springline/v1/skills/{sid}/delete")
    assert ok and gone["deleted"]
    ok, doc, _ = query(session, f"springline/v1/skills/{sid}")
    assert not ok and doc["status"] == 404


def test_published_demonstrations_are_stored(
    session: zenoh.Session, service: ServiceProcess
) -> None:
    sid = httpx.post(f"{service.url}/v1/skills", json=examples.SKILL).json()["id"]
    session.put(
        f"springline/v1/skills/{sid}/demonstrations",
        json.dumps(examples.DEMO).encode(),
        encoding=zenoh.Encoding.APPLICATION_JSON,
    )
    session.put(f"springline/v1/skills/{sid}/demonstrations", b"not json")
    count = 1
    deadline = time.monotonic() + 20
    while count < 2 and time.monotonic() < deadline:
        count = len(httpx.get(f"{service.url}/v1/skills/{sid}").json()["demonstrations"])
        time.sleep(0.02)
    assert count == 2
    metrics = httpx.get(f"{service.url}/metrics").text
    assert 'springline_demonstrations_received_total{outcome="refused"}' in metrics


def test_client_mode_through_a_router(small_problem: dict[str, Any]) -> None:
    """A Python router session in the middle; service and querier both in client mode."""
    from service_support import free_port

    port = free_port()
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    endpoint = json.dumps([f"tcp/127.0.0.1:{port}"])
    with (
        zenoh.open(cfg) as router,
        ServiceProcess(workers=1, zenoh_mode="client", zenoh_connect=endpoint, zenoh_listen="[]"),
    ):
        ccfg = _config(f"tcp/127.0.0.1:{port}")
        ccfg.insert_json5("mode", '"client"')
        with zenoh.open(ccfg) as client:
            ok, result, _ = query(client, "springline/v1/reproduce", small_problem)
            assert ok and len(result["reproduction"]) == 20
        del router


def test_two_instances_answer_each_query_once(small_problem: dict[str, Any]) -> None:
    """Shared keys are complete queryables: one instance runs each query, none runs it twice."""
    from service_support import free_port

    port = free_port()
    connect = json.dumps([f"tcp/127.0.0.1:{port}"])
    small_problem["confidence"] = False
    body = small_problem
    with (
        ServiceProcess(workers=1, zenoh_port=port) as a,
        ServiceProcess(workers=1, zenoh_connect=connect) as b,
    ):
        cfg = _config(a.zenoh_endpoint)
        cfg.insert_json5("connect/endpoints", json.dumps([a.zenoh_endpoint, b.zenoh_endpoint]))
        with zenoh.open(cfg) as s:
            deadline = time.monotonic() + 20
            while len(list(s.liveliness().get("springline/v1/alive/**", timeout=1))) < 2:
                assert time.monotonic() < deadline
                time.sleep(0.05)
            for _ in range(10):
                ok, _, _ = query(s, "springline/v1/reproduce", body)
                assert ok

        def solves(url: str) -> float:
            for line in httpx.get(url + "/metrics").text.splitlines():
                if line.startswith('springline_solve_seconds_count{operation="reproduce"'):
                    return float(line.rsplit(" ", 1)[1])
            return 0.0

        assert solves(a.url) + solves(b.url) == 10
