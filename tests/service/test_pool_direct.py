"""The solver pool on its own: crashes, overload, shutdown, cancellation, every caller kind.

The pool runs real worker processes (forked from its fork server); these tests drive it
directly, from threads and from an event loop.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest
from service_support import sample_problem

from springline.service.pool import SolverPool
from springline.service.settings import Settings


def _limits(**kw: Any):
    return Settings(zenoh=False, **kw).limits()


def _family(levels: int = 40) -> bytes:
    """A family request that keeps a worker busy for a while (well under the limit)."""
    return json.dumps(
        {"problem": sample_problem(1500), "levels": [i / levels for i in range(levels)]}
    ).encode()


SMALL = json.dumps(sample_problem(20, confidence=False)).encode()


def _busy_pid(pool: SolverPool, timeout: float = 30.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for slot in pool._slots:
            proc = slot.proc
            if slot.task is not None and proc is not None and proc.pid is not None:
                return proc.pid
        time.sleep(0.01)
    raise AssertionError("no worker became busy")


@pytest.fixture()
def pool():
    p = SolverPool(2, _limits(time_limit=60.0)).start()
    assert p.wait_ready(60)
    yield p
    p.close()


def test_a_killed_worker_answers_500_and_is_replaced(pool: SolverPool) -> None:
    future = pool.submit("family", _family())
    os.kill(_busy_pid(pool), signal.SIGKILL)
    outcome = future.result(timeout=60)
    assert outcome.status == 500
    assert json.loads(outcome.body)["title"] == "Solver process died"
    assert pool.wait_ready(60) and pool.restarts == 1
    again = pool.run("reproduce", SMALL)
    assert again.status == 200, again.body[:200]
    assert pool.status().busy == 0 and pool.status().queued == 0


def test_idle_workers_that_die_are_replaced_and_no_request_pays_for_it(pool: SolverPool) -> None:
    """A worker killed while idle is replaced; a request that reaches it before its feeder
    noticed goes to the replacement instead of being answered 500."""
    procs = [slot.proc for slot in pool._slots if slot.proc is not None]
    for proc in procs:
        os.kill(proc.pid, signal.SIGKILL)
    deadline = time.monotonic() + 10
    while any(proc.is_alive() for proc in procs) and time.monotonic() < deadline:
        time.sleep(0.005)
    outcomes = [pool.submit("reproduce", SMALL) for _ in range(4)]
    assert [f.result(timeout=60).status for f in outcomes] == [200] * 4
    assert pool.wait_ready(60) and pool.restarts == 2
    assert pool.status().busy == 0 and pool.status().queued == 0


def test_racing_threads_are_each_answered_once_and_nothing_is_lost(pool: SolverPool) -> None:
    """Racing threads, more of them than workers, and requests far larger than a pipe takes
    in one write, are each answered once, with nothing leaked."""
    big = SMALL + b" " * 3_000_000  # the same problem after trailing blanks: many writes
    expected = json.loads(pool.run("reproduce", SMALL).body)
    with ThreadPoolExecutor(8) as ex:
        bodies = [SMALL if i % 4 else big for i in range(48)]
        outcomes = list(ex.map(lambda b: pool.run("reproduce", b), bodies))
    assert [o.status for o in outcomes] == [200] * 48
    for o in outcomes:
        got = json.loads(o.body)
        assert (got["reproduction"], got["constraints"]) == (
            expected["reproduction"],
            expected["constraints"],
        )
    assert pool.status().busy == 0 and pool.status().queued == 0
    assert all(slot.task is None for slot in pool._slots) and pool.ready


def test_overload_is_refused_with_503_and_nothing_is_lost(pool: SolverPool) -> None:
    pool.max_queue = 2
    heavy = [pool.submit("family", _family(20)) for _ in range(2)]
    deadline = time.monotonic() + 30
    while pool.status().busy < 2 and time.monotonic() < deadline:  # both workers busy
        time.sleep(0.01)
    queued = [pool.submit("reproduce", SMALL) for _ in range(2)]
    refused = pool.submit("reproduce", SMALL).result(timeout=5)
    assert refused.status == 503 and json.loads(refused.body)["type"].endswith("overloaded")
    assert [f.result(timeout=120).status for f in heavy + queued] == [200] * 4
    assert pool.status().queued == 0 and pool.status().busy == 0


def test_close_answers_waiting_and_running_requests_with_503() -> None:
    p = SolverPool(1, _limits(time_limit=60.0)).start()
    assert p.wait_ready(60)
    running = p.submit("family", _family())
    _busy_pid(p)
    waiting = [p.submit("reproduce", SMALL) for _ in range(3)]
    p.close()
    statuses = [f.result(timeout=10).status for f in [running, *waiting]]
    assert statuses == [503] * 4
    assert p.submit("reproduce", SMALL).result(timeout=1).status == 503
    assert not p.ready


def test_on_an_event_loop_awaiting_callers_threads_and_cancellation_agree() -> None:
    async def main() -> None:
        p = SolverPool(2, _limits(time_limit=60.0)).start()
        while not p.ready:
            await asyncio.sleep(0.05)
        direct = await p.solve("reproduce", SMALL)
        with ThreadPoolExecutor(4) as ex:
            threaded = await asyncio.gather(
                *[asyncio.get_running_loop().run_in_executor(ex, p.run, "reproduce", SMALL)
                  for _ in range(8)]
            )  # fmt: skip
        assert direct.status == 200
        for o in threaded:  # the same answer (timings aside)
            a, b = json.loads(o.body), json.loads(direct.body)
            assert (a["reproduction"], a["constraints"]) == (b["reproduction"], b["constraints"])
        # a handler that gives up: its slot is not leaked, the next call is served
        slow = asyncio.ensure_future(p.solve("family", _family()))
        await asyncio.sleep(0.2)
        slow.cancel()
        many = await asyncio.gather(*[p.solve("reproduce", SMALL) for _ in range(6)])
        assert {o.status for o in many} == {200}
        deadline = time.monotonic() + 60
        while p.status().busy and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        assert p.status().busy == 0 and p.status().queued == 0
        p.close()

    asyncio.run(main())


def test_a_worker_past_its_deadline_is_killed_answered_503_and_replaced() -> None:
    """A worker that cannot answer (stopped here; a solve stuck in native code alike) is
    killed when its time limit and grace have passed, and a new one takes its place."""
    p = SolverPool(1, _limits(time_limit=0.5), grace=0.1).start()
    assert p.wait_ready(60)
    try:
        future = p.submit("family", _family())
        os.kill(_busy_pid(p), signal.SIGSTOP)
        started = time.monotonic()
        outcome = future.result(timeout=30)
        assert outcome.status == 503 and json.loads(outcome.body)["type"].endswith("timeout")
        assert time.monotonic() - started < 5
        assert p.wait_ready(60) and p.restarts == 1
        assert p.run("reproduce", SMALL).status == 200
    finally:
        p.close()


def test_abandoned_requests_free_their_queue_place_and_their_worker(pool: SolverPool) -> None:
    """Two running, two queued: abandoning a queued one frees its place (and payload) at
    once, abandoning a running one kills its worker (replaced, answered 499); nothing of
    theirs runs afterwards, and the pool takes new work."""
    heavy = json.dumps(  # ~20 s of solving: far past this test's abandons
        {"problem": sample_problem(3000), "constraint": "via", "samples": 1000}
    ).encode()
    running = [pool.submit("sensitivity", heavy) for _ in range(2)]
    _busy_pid(pool)
    deadline = time.monotonic() + 30
    while pool.status().busy < 2:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    queued = [pool.submit("sensitivity", heavy) for _ in range(2)]
    assert pool.status().queued == 2
    pool.abandon(queued[0])
    assert queued[0].cancelled() and pool.status().queued == 1
    pool.abandon(running[0])
    outcome = running[0].result(timeout=60)
    assert outcome.status == 499 and json.loads(outcome.body)["type"].endswith("/abandoned")
    assert pool.wait_ready(60) and pool.abandoned == 2
    assert pool.restarts == 1
    for f in (running[1], queued[1]):  # queued[1] may be on the replacement by now
        pool.abandon(f)
        assert f.cancelled() or f.result(timeout=60).status == 499
    deadline = time.monotonic() + 60
    while pool.status().busy or pool.status().queued:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert pool.run("reproduce", SMALL).status == 200


def test_an_answered_request_is_freed_by_reference_counting(pool: SolverPool) -> None:
    """Nothing of a request outlives its answer in a reference cycle: the cyclic collector
    finds none of it once the caller drops the future (a cycle between the request and its
    future once kept megabytes of skill documents alive until a rare full collection)."""
    import gc

    from springline.service.pool import _Task

    gc.disable()
    gc.collect()
    try:
        future = pool.submit("reproduce", SMALL)
        assert future.result(timeout=60).ok
        del future
        time.sleep(1.5)  # past a feeder's idle wake-up: nothing of the pool holds the task
        gc.set_debug(gc.DEBUG_SAVEALL)
        gc.collect()
        leaked = [o for o in gc.garbage if isinstance(o, _Task)]
        assert not leaked
    finally:
        gc.set_debug(0)
        gc.garbage.clear()
        gc.enable()
