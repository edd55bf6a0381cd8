"""Skill-size attacks and a zenoh flood on a real service: a skill's totals stay within the
limits across batches (REST and zenoh alike), every refused zenoh batch is reported on
`skills/<id>/refusals`, and payloads past the body limit are refused over zenoh as over REST.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import zenoh
from service_support import ServiceProcess, open_session

from springline.schemas.service import DemonstrationsRefusal

MAX_DEMOS = 5
MAX_POINTS = 60
BODY = 64 * 1024


def demo(n: int = 10, y: float = 0.0) -> dict[str, Any]:
    """A 3-D demonstration of `n` points."""
    return {"points": [[i / (n - 1), y, 0.0] for i in range(n)]}


@pytest.fixture(scope="module")
def svc() -> Iterator[ServiceProcess]:
    with ServiceProcess(
        workers=1, max_demonstrations=MAX_DEMOS, max_points=MAX_POINTS, max_body_bytes=BODY
    ) as s:
        yield s


@pytest.fixture(scope="module")
def session(svc: ServiceProcess) -> Iterator[zenoh.Session]:
    s = open_session(svc)
    yield s
    s.close()


def _skill(svc: ServiceProcess) -> str:
    r = httpx.post(svc.url + "/v1/skills", json={"name": "s", "demonstrations": [demo()]})
    assert r.status_code == 201, r.text
    return r.json()["id"]


def _count(svc: ServiceProcess, sid: str) -> int:
    return len(httpx.get(f"{svc.url}/v1/skills/{sid}", timeout=30).json()["demonstrations"])


def test_rest_batches_cannot_pass_the_skill_limits(svc: ServiceProcess) -> None:
    sid = _skill(svc)
    add = f"{svc.url}/v1/skills/{sid}/demonstrations"
    assert httpx.post(add, json=[demo(), demo()], timeout=30).json()["demonstrations"] == 3
    # a batch within the limits on its own, past them together with what the skill holds
    r = httpx.post(add, json=[demo(), demo(), demo()], timeout=30)
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem")
    doc = r.json()
    assert doc["errors"][0]["loc"] == ["demonstrations"] and str(MAX_DEMOS) in doc["detail"]
    # points: 3 x 10 held, 2 x 16 more would pass 60
    r = httpx.post(add, json=[demo(16), demo(16)], timeout=30)
    assert r.status_code == 422 and f"limit of {MAX_POINTS}" in r.json()["detail"]
    assert _count(svc, sid) == 3
    # what is stored can still be reproduced
    r = httpx.post(f"{svc.url}/v1/skills/{sid}/reproduce", json={}, timeout=60)
    assert r.status_code == 201, r.text


def test_concurrent_batches_cannot_pass_the_limit_together(svc: ServiceProcess) -> None:
    sid = _skill(svc)
    add = f"{svc.url}/v1/skills/{sid}/demonstrations"
    codes: list[int] = []

    def post() -> None:
        codes.append(httpx.post(add, json=[demo(), demo()], timeout=60).status_code)

    threads = [threading.Thread(target=post) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(codes) == [200, 200, 422, 422]
    assert _count(svc, sid) == MAX_DEMOS


class Refusals:
    """Every DemonstrationsRefusal published for one skill (`items`)."""

    def __init__(self, session: zenoh.Session, sid: str) -> None:
        self.sid = sid
        self._all: list[DemonstrationsRefusal] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber("springline/v1/skills/*/refusals", self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self._all.append(DemonstrationsRefusal.model_validate_json(sample.payload.to_bytes()))

    @property
    def items(self) -> list[DemonstrationsRefusal]:
        with self._lock:
            return [r for r in self._all if r.skill == self.sid]

    def wait_routed(self, session: zenoh.Session) -> None:
        """Publish invalid batches for another skill id until a refusal comes back: the
        subscription has reached the service."""
        probe = f"probe{self.sid}"
        deadline = time.monotonic() + 60
        while not any(r.skill == probe for r in list(self._all)):
            assert time.monotonic() < deadline, "no refusal ever came back"
            session.put(f"springline/v1/skills/{probe}/demonstrations", b"{}")
            time.sleep(1.0)

    def close(self) -> None:
        self._sub.undeclare()


def _settle(svc: ServiceProcess, sid: str, refusals: Refusals, published: int) -> int:
    """Wait until every published batch is stored or refused; the stored count."""
    deadline = time.monotonic() + 120
    while True:
        stored = _count(svc, sid) - 1
        if stored + len(refusals.items) >= published or time.monotonic() > deadline:
            return stored
        time.sleep(0.2)


def test_a_zenoh_flood_is_bounded_and_every_refusal_reported(
    svc: ServiceProcess, session: zenoh.Session
) -> None:
    """300 batches published as fast as zenoh takes them: the skill ends at its limit, and
    each batch is either stored or reported refused (none dropped in silence)."""
    sid = _skill(svc)
    refusals = Refusals(session, sid)
    refusals.wait_routed(session)
    key = f"springline/v1/skills/{sid}/demonstrations"
    published = 300
    try:
        for i in range(published):
            session.put(key, json.dumps(demo(10, i * 1e-3)).encode())
        stored = _settle(svc, sid, refusals, published)
        assert stored == MAX_DEMOS - 1
        assert stored + len(refusals.items) == published
        for r in refusals.items:
            assert r.skill == sid and r.problem.status in (422, 503)
        assert len({r.seq for r in refusals.items}) == len(refusals.items)
    finally:
        refusals.close()
    assert httpx.get(svc.url + "/healthz", timeout=30).status_code == 200


def test_zenoh_payloads_past_the_body_limit_are_refused(
    svc: ServiceProcess, session: zenoh.Session
) -> None:
    sid = _skill(svc)
    refusals = Refusals(session, sid)
    refusals.wait_routed(session)
    big = json.dumps(demo(4000)).encode()  # ~100 KB, past 64 KiB
    assert BODY < len(big) < 2 * BODY
    try:
        session.put(f"springline/v1/skills/{sid}/demonstrations", big)
        _settle(svc, sid, refusals, 1)
        (refusal,) = refusals.items
        assert refusal.problem.status == 413 and refusal.problem.errors[0].loc == ["payload"]
    finally:
        refusals.close()
    for key in ("springline/v1/reproduce", "springline/v1/skills"):
        (reply,) = list(session.get(key, payload=big, timeout=30))
        assert reply.err is not None
        doc = json.loads(reply.err.payload.to_bytes())
        assert doc["status"] == 413, doc
    assert _count(svc, sid) == 1


def test_a_zenoh_message_far_past_the_limit_is_dropped_by_zenoh(svc: ServiceProcess) -> None:
    """Past twice the body limit zenoh itself refuses the message before buffering it; the
    service lives on and answers the next session."""
    huge = b" " * (4 * BODY)
    with open_session(svc) as s:
        replies = list(s.get("springline/v1/reproduce", payload=huge, timeout=5))
        assert all(r.ok is None for r in replies)
    with open_session(svc) as s:
        (reply,) = list(s.get("springline/v1/health", timeout=30))
        assert reply.ok is not None
    assert httpx.get(svc.url + "/healthz", timeout=30).status_code == 200
