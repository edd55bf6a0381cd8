"""The engine pauses the cyclic garbage collector only while its calls run."""

from __future__ import annotations

import gc
import threading

from springline.engine import api


def test_collector_paused_during_a_call_and_restored_after() -> None:
    seen: list[bool] = []

    @api.single_threaded
    def probe() -> None:
        seen.append(gc.isenabled())

    assert gc.isenabled()
    probe()
    assert seen == [False]
    assert gc.isenabled()


def test_collector_stays_off_when_it_was_off() -> None:
    gc.disable()
    try:
        api.single_threaded(lambda: None)()
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_concurrent_calls_resume_collection_after_the_last() -> None:
    inside = threading.Barrier(2)
    release = threading.Event()
    states: list[bool] = []

    @api.single_threaded
    def slow() -> None:
        inside.wait(timeout=10)
        release.wait(timeout=10)

    t = threading.Thread(target=slow)
    t.start()

    @api.single_threaded
    def quick() -> None:
        inside.wait(timeout=10)

    quick()
    states.append(gc.isenabled())  # `slow` still runs: the collector stays paused
    release.set()
    t.join(timeout=10)
    states.append(gc.isenabled())
    assert states == [False, True]
