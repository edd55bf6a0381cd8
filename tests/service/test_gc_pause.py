"""The service pauses the cyclic garbage collector only while its engine calls run
(`springline.service.policy`; the engine itself leaves the collector alone)."""

from __future__ import annotations

import gc
import threading

import pytest

from springline.service import policy
from springline.service.app import operations


def test_collector_paused_during_a_call_and_restored_after() -> None:
    seen: list[bool] = []

    @policy.single_threaded
    def probe() -> None:
        seen.append(gc.isenabled())

    assert gc.isenabled()
    probe()
    assert seen == [False]
    assert gc.isenabled()


def test_collector_stays_off_when_it_was_off() -> None:
    gc.disable()
    try:
        policy.single_threaded(lambda: None)()
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_concurrent_calls_resume_collection_after_the_last() -> None:
    inside = threading.Barrier(2)
    release = threading.Event()
    states: list[bool] = []

    @policy.single_threaded
    def slow() -> None:
        inside.wait(timeout=10)
        release.wait(timeout=10)

    t = threading.Thread(target=slow)
    t.start()

    @policy.single_threaded
    def quick() -> None:
        inside.wait(timeout=10)

    quick()
    states.append(gc.isenabled())  # `slow` still runs: the collector stays paused
    release.set()
    t.join(timeout=10)
    states.append(gc.isenabled())
    assert states == [False, True]


def test_service_operations_run_the_engine_with_the_collector_paused_and_one_blas_thread(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from threadpoolctl import threadpool_info

    seen: list[tuple[bool, list[int]]] = []

    def probe(request, **kw):
        blas = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
        seen.append((gc.isenabled(), blas))
        raise RuntimeError("probe")

    monkeypatch.setattr(operations.engine, "solve", probe)
    points = [[0.0], [0.5], [1.0]]
    outcome = operations.answer("reproduce", {"demonstrations": [{"points": points}]})
    assert outcome.status == 500
    assert len(seen) == 1
    enabled, blas = seen[0]
    assert not enabled
    assert blas and all(n == 1 for n in blas)
    assert gc.isenabled()
