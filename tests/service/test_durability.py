"""A store killed with SIGKILL mid-write loses nothing acknowledged and keeps no partial record."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap

import pytest

from springline.service.store import SkillStore

WRITER = textwrap.dedent(
    """
    import sys
    from springline.schemas.service import SkillCreate
    from springline.service.store import SkillStore

    store = SkillStore(sys.argv[1])
    demos = [{"points": [[float(i), float(j)] for j in range(50)]} for i in range(20)]
    n = 0
    while True:
        skill = store.create_skill(SkillCreate(name=f"w{n}", demonstrations=demos))
        print(skill.id, flush=True)
        n += 1
    """
)


def _kill_mid_write(url: str, acks_wanted: int = 40) -> list[str]:
    proc = subprocess.Popen([sys.executable, "-c", WRITER, url], stdout=subprocess.PIPE, text=True)
    acked = []
    assert proc.stdout is not None
    while len(acked) < acks_wanted:
        line = proc.stdout.readline()
        if not line:
            break
        acked.append(line.strip())
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert len(acked) == acks_wanted, "writer stopped early"
    return acked


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_kill_minus_nine_loses_nothing_acknowledged(backend, request) -> None:
    url = request.getfixturevalue("sqlite_url" if backend == "sqlite" else "pg_url")
    acked = _kill_mid_write(url)
    store = SkillStore(url)
    page = store.list_skills(0, 500)
    stored = {s.id: s for s in page.items}
    missing = [i for i in acked if i not in stored]
    assert not missing, f"acknowledged skills lost: {missing}"
    # Every stored skill is whole: all 20 demonstrations, never a part of them.
    assert {s.demonstrations for s in page.items} == {20}
    if backend == "sqlite":
        path = url.removeprefix("sqlite:///")
        with sqlite3.connect(path) as conn:
            assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
            assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_service_killed_mid_write_keeps_every_acknowledged_skill(sqlite_url: str) -> None:
    """SIGKILL the whole service while clients keep creating skills; restart on the same file."""
    import threading

    import httpx
    from service_support import ServiceProcess

    demos = [{"points": [[float(i), float(j), 0.0] for j in range(40)]} for i in range(10)]
    skill = {"name": "k", "demonstrations": demos}
    acked: list[str] = []
    lock = threading.Lock()
    stop = threading.Event()
    svc = ServiceProcess(workers=1, store=sqlite_url, zenoh=False).start()

    def writer() -> None:
        with httpx.Client(base_url=svc.url, timeout=30) as c:
            while not stop.is_set():
                try:
                    r = c.post("/v1/skills", json=skill)
                except httpx.HTTPError:
                    return
                if r.status_code == 201:
                    with lock:
                        acked.append(r.json()["id"])

    threads = [threading.Thread(target=writer) for _ in range(4)]
    for t in threads:
        t.start()
    while len(acked) < 60 and any(t.is_alive() for t in threads):
        stop.wait(0.01)
    assert len(acked) >= 60, "the writers stopped before the kill"
    svc.kill()
    stop.set()
    for t in threads:
        t.join()
    with ServiceProcess(workers=1, store=sqlite_url, zenoh=False) as again:
        page = httpx.get(again.url + "/v1/skills", params={"limit": 500}).json()
    stored = {s["id"]: s for s in page["items"]}
    assert [i for i in acked if i not in stored] == []
    assert {s["demonstrations"] for s in page["items"]} == {10}
