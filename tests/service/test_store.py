"""The skill store on SQLite and PostgreSQL: the same code, transactions, idempotency."""

from __future__ import annotations

import json
import threading

import pytest

from springline.schemas import Demonstration
from springline.schemas.service import Skill, SkillCreate
from springline.service.store import IdempotencyConflict, SkillStore
from springline.service.store.store import SkillFull, SkillNotFound, fingerprint

DEMO = {"points": [[0.0, 0.0], [0.5, 0.2], [1.0, 0.0]]}


def _create(store: SkillStore, name: str = "s") -> str:
    return store.create_skill(SkillCreate(name=name, demonstrations=[DEMO])).id


def test_create_get_list_delete(store_url: str) -> None:
    store = SkillStore(store_url)
    ids = [_create(store, f"skill-{i}") for i in range(7)]
    skill = store.get_skill(ids[0])
    assert skill.name == "skill-0" and skill.dim == 2
    assert skill.demonstrations[0].points == DEMO["points"]
    first = store.list_skills(0, 5)
    second = store.list_skills(5, 5)
    assert first.total == 7 and first.next_offset == 5 and second.next_offset is None
    listed = [s.id for s in first.items + second.items]
    assert sorted(listed) == sorted(ids) and len(set(listed)) == 7
    assert store.delete_skill(ids[0]) is True
    assert store.delete_skill(ids[0]) is False
    with pytest.raises(SkillNotFound):
        store.get_skill(ids[0])
    store.close()


def test_demonstrations_append_all_or_nothing(store_url: str) -> None:
    store = SkillStore(store_url)
    sid = _create(store)
    good = Demonstration.model_validate(DEMO)
    bad = Demonstration.model_validate({"points": [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]})
    assert store.add_demonstrations(sid, [good, good]) == 3
    with pytest.raises(ValueError):
        store.add_demonstrations(sid, [good, bad])
    assert len(store.get_skill(sid).demonstrations) == 3
    with pytest.raises(SkillNotFound):
        store.add_demonstrations("sk-missing", [good])


def test_idempotent_writes_store_once(store_url: str) -> None:
    store = SkillStore(store_url)
    create = SkillCreate(name="once", demonstrations=[DEMO])
    fp = fingerprint(create.model_dump_json())
    calls = []

    def write(conn):
        calls.append(1)
        skill = store.insert_skill(conn, create)
        return 201, skill.model_dump_json().encode()

    first = store.idempotent("skills.create", "key-1", fp, write)
    again = store.idempotent("skills.create", "key-1", fp, write)
    assert again.replayed and again.body == first.body and len(calls) == 1
    assert store.list_skills().total == 1
    with pytest.raises(IdempotencyConflict):
        store.idempotent("skills.create", "key-1", fingerprint("other"), write)


def test_concurrent_retries_store_once(store_url: str) -> None:
    store = SkillStore(store_url)
    create = SkillCreate(name="race", demonstrations=[DEMO])
    fp = fingerprint(create.model_dump_json())
    bodies: list[bytes] = []
    errors: list[BaseException] = []

    def write(conn):
        skill = store.insert_skill(conn, create)
        return 201, skill.model_dump_json().encode()

    def attempt() -> None:
        try:
            bodies.append(store.idempotent("skills.create", "same", fp, write).body)
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=attempt) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(set(bodies)) == 1
    assert store.list_skills().total == 1


def test_reproductions_page(store_url: str) -> None:
    store = SkillStore(store_url)
    sid = _create(store)
    result = json.dumps(
        {
            "reproduction": [[0.0, 0.0]],
            "objective": 1.0,
            "energies": {"approximation": 1.0, "stretching": 0.0, "bending": 0.0},
            "constraints": [],
            "solver": {"name": "x", "status": "optimal"},
        }
    ).encode()
    for i in range(3):
        store.idempotent(
            "r",
            None,
            "",
            lambda c, i=i: (201, store.insert_reproduction(c, sid, {"nodes": i + 3}, result)),
        )
    page = store.list_reproductions(sid, 0, 2)
    assert page.total == 3 and len(page.items) == 2 and page.next_offset == 2
    assert page.items[0].result.objective == 1.0
    assert store.get_skill(sid).reproductions == 3
    one = json.loads(store.get_reproduction(sid, page.items[0].id))
    assert one["request"]["nodes"] in (3, 4, 5)
    store.delete_skill(sid)
    with pytest.raises(SkillNotFound):
        store.list_reproductions(sid)


def test_restart_keeps_every_skill(store_url: str) -> None:
    store = SkillStore(store_url)
    ids = {_create(store, f"k{i}") for i in range(20)}
    store.close()
    reopened = SkillStore(store_url)
    assert {s.id for s in reopened.list_skills(0, 100).items} == ids


def test_skill_totals_are_bounded_across_batches(store_url: str) -> None:
    store = SkillStore(store_url)
    sid = _create(store)  # 1 demonstration, 3 points
    body = Demonstration.model_validate(DEMO).model_dump_json()
    add = store.add_prepared_demonstrations
    assert add(sid, 2, [body, body], [3, 3], max_demonstrations=4, max_points=100) == 3
    with pytest.raises(SkillFull, match="limit of 4"):
        add(sid, 2, [body, body], [3, 3], max_demonstrations=4, max_points=100)
    with pytest.raises(SkillFull, match="limit of 10"):
        add(sid, 2, [body], [3], max_demonstrations=4, max_points=10)
    assert len(store.get_skill(sid).demonstrations) == 3
    store.close()


def test_get_skill_json_is_get_skill(store_url: str) -> None:
    store = SkillStore(store_url)
    sid = store.create_skill(
        SkillCreate(name="n", description="d", demonstrations=[DEMO], defaults={"nodes": 5})
    ).id
    assert Skill.model_validate_json(store.get_skill_json(sid)) == store.get_skill(sid)
    store.close()


def test_a_store_from_before_the_points_column_is_migrated(sqlite_url: str) -> None:
    """A store made before `points` existed opens, gains the column, and counts old rows."""
    store = SkillStore(sqlite_url)
    sid = _create(store)
    with store.engine.begin() as conn:  # back to the old table: no points column
        conn.exec_driver_sql("ALTER TABLE springline_demonstrations DROP COLUMN points")
    store.close()
    store = SkillStore(sqlite_url)
    body = Demonstration.model_validate(DEMO).model_dump_json().encode()
    with pytest.raises(SkillFull, match="holds 3 points"):
        store.add_prepared_demonstrations(sid, 2, [body], [3], max_points=5)
    store.close()
