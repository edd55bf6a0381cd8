"""Calls spread over two service instances sharing one store, and failing over when one dies.

Two `springline serve` processes share a SQLite file (and a PostgreSQL database when
SPRINGLINE_TEST_PG_DSN is set); four threads make 200 calls through one client while the
first instance is killed (SIGKILL) once 60 have been answered: every call must be answered,
both instances must have answered before the kill, and the store must hold each stored
reproduction once (a retried write carries its Idempotency-Key).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import pytest
from service_support import ServiceProcess, free_port, sample_problem
from support.pg import fresh_database

import springline.client as sdk

CALLS = 200
KILL_AFTER = 60


class ServeProcess(ServiceProcess):
    """`springline serve` (the console script), settings from SPRINGLINE_* variables."""

    command = (str(Path(sys.executable).with_name("springline")), "serve")


def _start_pair(store: str, **settings: Any) -> list[ServiceProcess]:
    """Two instances, `alpha` and `beta`, started side by side."""
    pair = [
        ServeProcess(workers=1, store=store, instance=name, **settings)
        for name in ("alpha", "beta")
    ]
    errors: list[BaseException] = []

    def start(svc: ServiceProcess) -> None:
        try:
            svc.start()
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=start, args=(svc,)) for svc in pair]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        for svc in pair:
            svc.stop()
        raise errors[0]
    return pair


@pytest.fixture(params=["sqlite", "postgresql"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """One store for both instances: a SQLite file, or a fresh PostgreSQL database."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'shared.db'}"
        return
    with fresh_database() as url:
        yield url


ROUTER = textwrap.dedent(
    """
    import json, sys, time, zenoh
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
    session = zenoh.open(cfg)
    print("up", flush=True)
    time.sleep(3600)
    """
)


@pytest.fixture
def router() -> Iterator[str]:
    """A zenoh router in its own process on a free loopback port; its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-c", ROUTER, endpoint], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "up"
    yield endpoint
    proc.kill()
    proc.wait(timeout=10)


def _run(
    client: sdk.Client | sdk.ZenohClient, pair: list[ServiceProcess]
) -> tuple[list[Any], dict[str, set[str]]]:
    """200 calls from four threads (a health check every third, else a keyed stored
    reproduction), the first instance killed once 60 are answered; the results, and which
    instances answered health checks before and after the kill."""
    problem = sample_problem(20)
    skill = client.create_skill("spread", problem["demonstrations"], defaults={"nodes": 20})
    answered = 0
    lock = threading.Lock()
    killed = threading.Event()
    seen: dict[str, set[str]] = {"before": set(), "after": set()}

    def call(i: int) -> Any:
        nonlocal answered
        after = killed.is_set()
        if i % 3 == 0:  # not every other call: the round robin would put them all on one
            result: Any = client.health()
            seen["after" if after else "before"].add(result.instance)
        else:
            result = client.reproduce_skill(skill.id, constraints=problem["constraints"])
        with lock:
            answered += 1
            if answered == KILL_AFTER:
                pair[0].kill()
                killed.set()
        return result

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(call, range(CALLS)))
    stored = [r for r in results if isinstance(r, sdk.StoredReproduction)]
    ids = {r.id for r in stored}
    listed: set[str] = set()
    offset: int | None = 0
    while offset is not None:
        page = client.list_reproductions(skill.id, offset, 100)
        listed |= {item.id for item in page.items}
        offset = page.next_offset
    assert listed == ids, "the store holds each stored reproduction exactly once"
    return results, seen


def _check(results: list[Any], seen: dict[str, set[str]]) -> None:
    assert len(results) == CALLS and all(r is not None for r in results)
    stored = [r.id for r in results if isinstance(r, sdk.StoredReproduction)]
    assert len(set(stored)) == len(stored) == CALLS - len(range(0, CALLS, 3))
    assert seen["before"] == {"alpha", "beta"}, "calls are spread over both instances"
    assert seen["after"] <= {"beta"}


def test_http_calls_spread_and_fail_over(store: str) -> None:
    pair = _start_pair(store, zenoh=False)
    try:
        with sdk.Client([svc.url for svc in pair], retries=3) as client:
            results, seen = _run(client, pair)
        _check(results, seen)
        with pytest.raises(httpx.ConnectError):
            httpx.get(pair[0].url + "/healthz", timeout=1)
    finally:
        for svc in pair:
            svc.stop()


def test_zenoh_calls_spread_and_fail_over(store: str, router: str) -> None:
    pair = _start_pair(store, zenoh_mode="client", zenoh_connect=f'["{router}"]', zenoh_listen="[]")
    try:
        with sdk.ZenohClient([router], mode="client", retries=3) as client:
            assert _wait(lambda: set(client.instances.members) == {"alpha", "beta"})
            results, seen = _run(client, pair)
            assert _wait(lambda: client.instances.members == ["beta"])
        _check(results, seen)
    finally:
        for svc in pair:
            svc.stop()


LIMITS = {"max_nodes": 1, "max_dimensions": 1, "max_demonstrations": 1, "max_points": 2,
          "max_constraints": 0, "max_obstacles": 0, "max_samples": 2, "max_levels": 1,
          "max_body_bytes": 1024, "time_limit": 1.0}  # fmt: skip


def _mock(down: set[str], how: str = "connect") -> tuple[sdk.Client, list[str]]:
    """A client of two URLs over a mock transport; the hosts in `down` fail as `how` says."""
    hosts: list[str] = []

    def handler(request: httpx.Request) -> httpx.Response:
        hosts.append(request.url.host)
        if request.url.host in down:
            if how == "connect":
                raise httpx.ConnectError("refused", request=request)
            raise httpx.ReadError("connection reset", request=request)
        if request.method == "POST":
            return httpx.Response(200, json={"id": "sk1", "demonstrations": 1})
        return httpx.Response(200, json=LIMITS)

    client = sdk.Client(["http://a", "http://b"], transport=httpx.MockTransport(handler), backoff=0)
    return client, hosts


def test_round_robin_over_live_urls() -> None:
    client, hosts = _mock(set())
    for _ in range(6):
        client.limits()
    assert hosts == ["a", "b"] * 3
    client, hosts = _mock({"a"})
    for _ in range(6):
        client.limits()
    assert hosts.count("a") == 1 and hosts.count("b") == 6, "a refused once, then skipped"


def test_only_safe_calls_fail_over() -> None:
    demo = [{"points": [[0.0, 0.0], [1.0, 1.0]]}]
    client, hosts = _mock({"a"})  # refused: nothing was sent, any call may go on
    assert client.add_demonstrations("sk1", demo)["demonstrations"] == 1
    assert hosts == ["a", "b"]
    client, hosts = _mock({"a"}, how="reset")  # the request may have arrived
    with pytest.raises(sdk.TransportError):
        client.add_demonstrations("sk1", demo)
    assert hosts == ["a"]
    client, hosts = _mock({"a"}, how="reset")
    assert client.limits().max_nodes == 1  # a read is retried on the other instance
    assert hosts == ["a", "b"]


def _wait(predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
    import time

    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True
