"""HTTP resource attacks on a real service: silent, slow and idle connections, oversized headers,
a full queue and clients that give up. Each is cut off or refused, and /healthz still answers.

The waits below are for events (a socket closed, a counter reaching its value), bounded only so
that a broken service fails instead of hanging; nothing asserts how fast anything happened.
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from service_support import ServiceProcess, metric, sample_problem

# seconds of solving (about 8 s at 8,000 nodes on a quiet machine; 3,000 nodes took 3.2 s once the
# engine got faster, under the 3 s the clients of these tests wait)
HEAVY = json.dumps({"problem": sample_problem(8000), "constraint": "via", "samples": 1000}).encode()


@pytest.fixture(scope="module")
def svc() -> Iterator[ServiceProcess]:
    with ServiceProcess(
        workers=1,
        zenoh=False,
        max_queue=2,
        timeout_headers=1.0,
        timeout_body=1.0,
        timeout_keep_alive=1.0,
        time_limit=60,
    ) as s:
        yield s


def _connect(svc: ServiceProcess) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", svc.port), timeout=30)
    return s


def _closed_by_server(s: socket.socket, timeout: float = 30.0) -> bytes:
    """Everything the server sends until it closes the connection (raises if it never does)."""
    s.settimeout(timeout)
    data = b""
    while chunk := s.recv(65536):
        data += chunk
    return data


def _healthy(svc: ServiceProcess) -> None:
    assert httpx.get(svc.url + "/healthz", timeout=30).status_code == 200


def test_a_silent_connection_is_closed(svc: ServiceProcess) -> None:
    with _connect(svc) as s:
        assert _closed_by_server(s) == b""
    _healthy(svc)


def test_headers_sent_a_line_at_a_time_are_cut_off(svc: ServiceProcess) -> None:
    with _connect(svc) as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
        sent = 0
        try:
            for i in range(200):  # 60 s of headers if the server never closes
                s.sendall(f"X-Slow-{i}: 1\r\n".encode())
                sent += 1
                time.sleep(0.3)
        except OSError:  # reset: the server has closed the connection
            pass
        else:
            pytest.fail("the server kept a connection sending headers for 60 s")
    assert sent < 200
    _healthy(svc)


def test_a_slow_body_is_408(svc: ServiceProcess) -> None:
    with _connect(svc) as s:
        s.sendall(
            b"POST /v1/reproduce HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b"Content-Length: 1000\r\n\r\n{"
        )
        answer = b""
        try:
            for _ in range(200):
                s.sendall(b" ")
                time.sleep(0.3)
        except OSError:
            pass
        answer = _closed_by_server(s)
    head, _, body = answer.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 408"), answer[:200]
    assert b"application/problem+json" in head.lower()
    doc = json.loads(body)
    assert doc["status"] == 408 and doc["errors"][0]["loc"] == ["body"]
    _healthy(svc)


def test_oversized_headers_are_431(svc: ServiceProcess) -> None:
    with _connect(svc) as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
        for i in range(64):
            s.sendall(f"X-Big-{i}: {'a' * 4000}\r\n".encode())
        answer = _closed_by_server(s)
    head, _, body = answer.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 431") and json.loads(body)["status"] == 431
    _healthy(svc)


def test_idle_connections_do_not_lock_out_a_new_client() -> None:
    """Three times `limit_concurrency` idle sockets (headers never sent, the header deadline
    far away): the oldest idle ones are closed to make room, and /healthz gets in."""
    limit = 20
    with ServiceProcess(
        workers=1, zenoh=False, limit_concurrency=limit, timeout_headers=120
    ) as svc:
        idle = [_connect(svc) for _ in range(3 * limit)]
        try:
            for _ in range(5):
                _healthy(svc)
            closed = 0
            for s in idle:
                s.settimeout(0.2)
                try:
                    closed += s.recv(1) == b""
                except TimeoutError:
                    pass
                except OSError:
                    closed += 1
            assert closed >= 2 * limit  # at most `limit` stay open
        finally:
            for s in idle:
                s.close()


def _heavy_then_gone(svc: ServiceProcess, after: float) -> None:
    """Send a heavy solve and disconnect after `after` seconds without reading the answer."""
    with _connect(svc) as s:
        s.sendall(
            b"POST /v1/sensitivity HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            + f"Content-Length: {len(HEAVY)}\r\n\r\n".encode()
            + HEAVY
        )
        time.sleep(after)


def _wait_for(check, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not check():
        assert time.monotonic() < deadline, "the expected state never came"
        time.sleep(0.1)


def test_abandoned_requests_free_the_worker_and_the_queue(svc: ServiceProcess) -> None:
    """One worker, two queue places: three heavy solves whose clients leave after a second
    take nothing with them: the running one's worker is replaced, the queued ones dropped,
    and the next request runs at once on an idle pool (nothing of theirs was solved)."""
    # start on a warm worker (on a loaded machine it may still be warming up)
    _wait_for(lambda: httpx.get(svc.url + "/readyz", timeout=30).status_code == 200)
    killed = metric(svc.url, "springline_workers_replaced", reason="killed")
    abandoned = metric(svc.url, "springline_requests_abandoned")
    with ThreadPoolExecutor(3) as ex:
        list(ex.map(lambda _: _heavy_then_gone(svc, 1.0), range(3)))
    _wait_for(lambda: metric(svc.url, "springline_requests_abandoned") == abandoned + 3)
    assert metric(svc.url, "springline_workers_replaced", reason="killed") == killed + 1
    pool = httpx.get(svc.url + "/healthz", timeout=30).json()["pool"]
    assert pool["queued"] == 0
    _wait_for(lambda: httpx.get(svc.url + "/readyz", timeout=30).status_code == 200)
    r = httpx.post(svc.url + "/v1/reproduce", json=sample_problem(20), timeout=60)
    assert r.status_code == 200
    solved = metric(
        svc.url, "springline_solve_seconds_count", operation="sensitivity", status="200"
    )
    assert solved == 0


def test_a_full_queue_is_503_with_retry_after(svc: ServiceProcess) -> None:
    """One worker and two queue places: of six heavy solves at once, three are refused 503
    (`overloaded`, with Retry-After); the clients of the rest give up (and free the pool)."""

    def post(_: int) -> httpx.Response | None:
        try:
            return httpx.post(
                svc.url + "/v1/sensitivity",
                content=HEAVY,
                headers={"Content-Type": "application/json"},
                timeout=3.0,
            )
        except httpx.TimeoutException:
            return None

    _wait_for(lambda: httpx.get(svc.url + "/readyz", timeout=30).status_code == 200)
    with ThreadPoolExecutor(6) as ex:
        answers = list(ex.map(post, range(6)))
    refused = [r for r in answers if r is not None]
    assert len(refused) == 3, [r.status_code for r in refused]
    for r in refused:
        assert r.status_code == 503 and r.headers["retry-after"].isdigit()
        assert r.headers["content-type"].startswith("application/problem+json")
        assert r.json()["type"].endswith("/overloaded")
    _wait_for(lambda: httpx.get(svc.url + "/healthz", timeout=30).json()["pool"]["queued"] == 0)
    _healthy(svc)


def test_past_the_connection_limit_busy_connections_get_a_503_problem() -> None:
    """`limit_concurrency` connections all in the middle of a request (a body still coming):
    none is idle to close, so the next request is refused 503 `overloaded`, as a problem
    document with Retry-After; once they go, the service answers again."""
    limit = 8
    with ServiceProcess(workers=1, zenoh=False, limit_concurrency=limit, timeout_body=120) as svc:
        busy = [_connect(svc) for _ in range(limit)]
        try:
            for s in busy:
                s.sendall(b"POST /v1/reproduce HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n{")
            deadline = time.monotonic() + 60  # until every request is in flight in the service
            while (r := httpx.get(svc.url + "/healthz", timeout=30)).status_code == 200:
                assert time.monotonic() < deadline, "never refused"
                time.sleep(0.1)
            assert r.status_code == 503 and r.headers["retry-after"] == "1"
            assert r.headers["content-type"] == "application/problem+json"
            assert r.json()["type"].endswith("/overloaded")
        finally:
            for s in busy:
                s.close()
        _wait_for(lambda: httpx.get(svc.url + "/healthz", timeout=30).status_code == 200)
