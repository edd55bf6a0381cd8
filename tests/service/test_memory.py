"""The front end's memory and document plumbing: the heap trimmer, the worker pipe in parts,
prepared skill documents cut at their sizes."""

from __future__ import annotations

import json
import multiprocessing
import time

import pytest

from springline.service.app.skill_docs import Prepared
from springline.service.memory import Activity, HeapTrimmer, _libc, keep_heap_warm, rss_mib
from springline.service.worker import Request, recv_answer, recv_request, send_answer, send_request

glibc = pytest.mark.skipif(_libc() is None, reason="the trimmer needs glibc's malloc_trim")


def _wait_for(condition, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


@glibc
def test_the_trimmer_gives_freed_heap_back_once_quiet_and_not_before() -> None:
    """Freed blocks stay resident while a large request runs; once it has ended and the
    process is quiet, the trimmer hands them back to the system."""
    keep_heap_warm()
    activity = Activity()
    trimmer = HeapTrimmer(activity, period=0.05, settle=0.2).start()
    try:
        with activity.running():
            blocks = [b"x" * (8 << 20) for _ in range(12)]  # 96 MiB from the heap, touched
            grown = rss_mib()
            del blocks
            time.sleep(0.5)  # several periods: a large request runs, nothing is trimmed
            assert trimmer.trims == 0
            assert rss_mib() > grown - 16
        assert _wait_for(lambda: rss_mib() < grown - 64)
        assert trimmer.trims >= 1
    finally:
        trimmer.close()


def test_activity_is_quiet_only_once_every_large_request_has_ended() -> None:
    activity = Activity()
    with activity.running(), activity.running():
        assert activity.quiet_for() == 0.0
    assert activity.quiet_for() >= 0.0
    activity.begin()
    assert activity.quiet_for() == 0.0
    activity.end()
    time.sleep(0.01)
    assert activity.quiet_for() > 0.0


@pytest.mark.parametrize("payload", [b'{"a": 1}', [b'{"a"', b": ", b"1}"], [], [b""]])
def test_a_request_in_parts_arrives_joined(payload: bytes | list[bytes]) -> None:
    front, worker = multiprocessing.Pipe(duplex=True)
    send_request(front, Request("reproduce", payload, 2.5))
    got = recv_request(worker)
    whole = payload if isinstance(payload, bytes) else b"".join(payload)
    assert (got.name, got.payload, got.time_limit) == ("reproduce", whole, 2.5)
    send_answer(worker, 422, b'{"status": 422}', 0.25, retiring=True)
    answer = recv_answer(front)
    assert (answer.status, answer.body, answer.seconds, answer.retiring) == (
        422,
        b'{"status": 422}',
        0.25,
        True,
    )


def test_a_prepared_document_is_cut_at_its_sizes() -> None:
    """Each demonstration comes back as it was encoded, multi-byte text included (the sizes
    are in bytes), and the header without the sizes."""
    demos = ['{"points":[[0.0,1.0]]}', '{"points":[[2.5,3.5]],"note":"é ü 日本"}', "{}"]
    header = {"dim": 2, "points": [1, 1, 0]}
    back = Prepared.decode(Prepared(header, demos).encode())
    assert back.demonstrations == demos
    assert back.header == header
    assert back.points == 2
    assert json.loads(back.demonstrations[1])["note"] == "é ü 日本"
