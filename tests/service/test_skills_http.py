"""Skills over REST: create, list, get, delete, reproduce, reproductions, idempotency."""

from __future__ import annotations

import uuid
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from service_support import ServiceProcess

from springline.schemas.service import Skill, SkillPage, StoredReproduction
from springline.service.http import examples


@pytest.fixture
def http(service: ServiceProcess):
    with httpx.Client(base_url=service.url, timeout=60) as client:
        yield client


def _create(http: httpx.Client, **headers: str) -> httpx.Response:
    return http.post("/v1/skills", json=examples.SKILL, headers=headers)


def test_skill_lifecycle(http: httpx.Client) -> None:
    r = _create(http)
    assert r.status_code == 201, r.text
    skill = Skill.model_validate_json(r.content)
    assert skill.defaults == {"nodes": 8, "stretch": 1.0, "bend": 1.0}
    assert http.get(f"/v1/skills/{skill.id}").json()["id"] == skill.id
    r = http.post(f"/v1/skills/{skill.id}/reproduce", json=examples.SKILL_REPRODUCE)
    assert r.status_code == 201, r.text
    stored = StoredReproduction.model_validate_json(r.content)
    assert stored.skill_id == skill.id and len(stored.result.reproduction) == 8
    assert stored.request == examples.SKILL_REPRODUCE
    page = http.get(f"/v1/skills/{skill.id}/reproductions").json()
    assert page["total"] == 1 and page["items"][0]["id"] == stored.id
    one = http.get(f"/v1/skills/{skill.id}/reproductions/{stored.id}")
    assert one.status_code == 200 and one.json()["id"] == stored.id
    assert http.delete(f"/v1/skills/{skill.id}").status_code == 204
    assert http.get(f"/v1/skills/{skill.id}").status_code == 404
    assert http.delete(f"/v1/skills/{skill.id}").status_code == 404
    assert http.post(f"/v1/skills/{skill.id}/reproduce", json={}).status_code == 404


def test_pagination(http: httpx.Client) -> None:
    made = {_create(http).json()["id"] for _ in range(5)}
    seen: set[str] = set()
    offset = 0
    while offset is not None:
        page = SkillPage.model_validate_json(
            http.get("/v1/skills", params={"offset": offset, "limit": 2}).content
        )
        assert len(page.items) <= 2
        seen |= {s.id for s in page.items}
        offset = page.next_offset
    assert made <= seen


def test_idempotent_create_and_reproduce(http: httpx.Client) -> None:
    key = uuid.uuid4().hex
    first = _create(http, **{"Idempotency-Key": key})
    with ThreadPoolExecutor(6) as pool:
        retries = list(pool.map(lambda _: _create(http, **{"Idempotency-Key": key}), range(6)))
    assert {r.json()["id"] for r in retries} == {first.json()["id"]}
    sid = first.json()["id"]
    conflict = http.post(
        "/v1/skills", json=examples.SKILL | {"name": "other"}, headers={"Idempotency-Key": key}
    )
    assert conflict.status_code == 409
    assert conflict.headers["content-type"].startswith("application/problem+json")
    rkey = uuid.uuid4().hex
    answers = [
        http.post(f"/v1/skills/{sid}/reproduce", json={}, headers={"Idempotency-Key": rkey})
        for _ in range(3)
    ]
    assert len({a.json()["id"] for a in answers}) == 1
    assert http.get(f"/v1/skills/{sid}/reproductions").json()["total"] == 1


def test_skill_refusals_are_problems(http: httpx.Client) -> None:
    r = http.post("/v1/skills", json={"name": "", "demonstrations": []})
    assert r.status_code == 422
    locs = [tuple(e["loc"]) for e in r.json()["errors"]]
    assert ("name",) in locs and ("demonstrations",) in locs
    sid = _create(http).json()["id"]
    r = http.post(f"/v1/skills/{sid}/reproduce", json={"nodes": 2})
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["nodes"]
    r = http.post(
        f"/v1/skills/{sid}/reproduce", json={"constraints": [{"node": 50, "center": [0, 0, 0]}]}
    )
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["constraints", 0, "node"]
    r = http.post(f"/v1/skills/{sid}/demonstrations", json={"points": [[0.0, 0.0], [1.0, 1.0]]})
    assert r.status_code == 422
    r = http.post(f"/v1/skills/{sid}/demonstrations", json=[examples.DEMO, examples.DEMO])
    assert r.status_code == 200 and r.json()["demonstrations"] == 3
    assert http.get("/v1/skills/not%20an%20id").status_code in (404, 422)


def test_restart_keeps_every_skill(tmp_path) -> None:
    store = f"sqlite:///{tmp_path / 'restart.db'}"
    with (
        ServiceProcess(workers=1, store=store, zenoh=False) as svc,
        httpx.Client(base_url=svc.url) as c,
    ):
        ids = {c.post("/v1/skills", json=examples.SKILL).json()["id"] for _ in range(10)}
    with (
        ServiceProcess(workers=1, store=store, zenoh=False) as svc,
        httpx.Client(base_url=svc.url) as c,
    ):
        page = c.get("/v1/skills", params={"limit": 100}).json()
    assert {s["id"] for s in page["items"]} == ids


def test_postgres_store_shared_by_two_services(pg_url: str) -> None:
    with (
        ServiceProcess(workers=1, store=pg_url, zenoh=False) as a,
        ServiceProcess(workers=1, store=pg_url, zenoh=False) as b,
        httpx.Client(base_url=a.url) as ca,
        httpx.Client(base_url=b.url) as cb,
    ):
        sid = ca.post("/v1/skills", json=examples.SKILL).json()["id"]
        assert cb.get(f"/v1/skills/{sid}").status_code == 200
        key = uuid.uuid4().hex
        r1 = ca.post(f"/v1/skills/{sid}/reproduce", json={}, headers={"Idempotency-Key": key})
        r2 = cb.post(f"/v1/skills/{sid}/reproduce", json={}, headers={"Idempotency-Key": key})
        assert r1.status_code == r2.status_code == 201
        assert r1.json()["id"] == r2.json()["id"]
        assert ca.get(f"/v1/skills/{sid}/reproductions").json()["total"] == 1
