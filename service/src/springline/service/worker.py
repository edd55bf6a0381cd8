"""A solver worker process: its main loop, its process policy and its wire format.

The pool (`pool.py`) starts each worker with one end of a `multiprocessing.Pipe`; the two
sides exchange whole messages with `Connection.send_bytes` / `recv_bytes`:

- request: a header (time limit in seconds, length of the operation's name, number of
  payload parts) with the name, then each part of the request's JSON as it arrived (an HTTP
  body's chunks, or one part): the worker joins them;
- answer: a header (HTTP status, seconds spent in `answer`, whether the worker retires),
  then the result or problem JSON.

Headers and bodies travel as messages of their own so that the front end never copies a
document to prepend or strip a header: a skill document is megabytes, and each copy of it
holds the front end's GIL (and so its event loop) for milliseconds.

After each answer the worker hands freed heap back to the system (`memory.trim`: glibc keeps
it otherwise, and one large solve left a worker at 418 MB for good); when its resident size
stays past its bounds even so (a share over its warm-up size, or an absolute size), it says
it retires and exits, and the pool starts a fresh one.

The worker validates, solves and serialises through the application layer
(`app.operations.answer`), so its bytes are those the CLI and every transport send.
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import struct
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection

from .memory import pin_mmap_threshold, rss_mib, trim

READY = b"ready"
"""The first message of a worker: it has warmed up and takes requests."""

_REQUEST = struct.Struct("!dII")  # time limit, length of the operation's name, parts
_ANSWER = struct.Struct("!Hd?")  # status, seconds spent, retiring
_WARMUP = (
    b'{"demonstrations": [{"points": [[0, 0], [0.5, 0.2], [1, 0.1], [1.5, 0.1], [2, 0]]}], '
    b'"constraints": [{"node": 0, "center": [0, 0]}, {"node": 2, "center": [1, 0.2], '
    b'"radius": 0.01}], "obstacles": [{"kind": "sphere", "center": [0.5, -0.3], "radius": 0.1}]}'
)


Payload = bytes | list[bytes]
"""A request's JSON: whole, or in parts to be joined (an HTTP body's chunks)."""


@dataclass(frozen=True, slots=True)
class Request:
    """One operation for a worker."""

    name: str
    payload: Payload
    time_limit: float


def payload_size(payload: Payload) -> int:
    """Bytes of a payload, whole or in parts."""
    return len(payload) if isinstance(payload, bytes) else sum(map(len, payload))


@dataclass(frozen=True, slots=True)
class Answer:
    """What a worker answered: the status and body of an `Outcome`, and the time it took."""

    status: int
    body: bytes
    seconds: float
    retiring: bool = False


def send_request(conn: Connection, request: Request) -> None:
    """Send `request` (front end -> worker): its header, then each part of its payload."""
    name = request.name.encode()
    parts = [request.payload] if isinstance(request.payload, bytes) else request.payload
    conn.send_bytes(_REQUEST.pack(request.time_limit, len(name), len(parts)) + name)
    for part in parts:
        conn.send_bytes(part)


def recv_request(conn: Connection) -> Request:
    """Receive the next request (its payload joined)."""
    head = conn.recv_bytes()
    time_limit, size, count = _REQUEST.unpack_from(head)
    name = head[_REQUEST.size : _REQUEST.size + size].decode()
    parts = [conn.recv_bytes() for _ in range(count)]
    return Request(name, parts[0] if len(parts) == 1 else b"".join(parts), time_limit)


def send_answer(
    conn: Connection, status: int, body: bytes, seconds: float, retiring: bool = False
) -> None:
    """Send an answer (worker -> front end): its header, then its body."""
    conn.send_bytes(_ANSWER.pack(status, seconds, retiring))
    conn.send_bytes(body)


def recv_answer(conn: Connection) -> Answer:
    """Receive an answer (the body as its own message: nothing copied to strip a header)."""
    status, seconds, retiring = _ANSWER.unpack(conn.recv_bytes())
    return Answer(status, conn.recv_bytes(), seconds, retiring)


def release_memory(warm: float, growth: float, most: float) -> bool:
    """Hand freed heap back to the system when this process has grown past its warm-up size
    `warm` by more than 10 %; True when it then stays past `warm * (1 + growth)` or `most`
    MiB: time to retire (a fresh worker starts at the warm-up size)."""
    rss = rss_mib()
    if rss > warm * 1.1:
        trim()
        rss = rss_mib()
    return rss > min(most, warm * (1 + growth))


def apply_process_policy(nice: int) -> None:
    """How a worker process runs: Ctrl-C is the front end's to handle (it stops the workers),
    `nice` lowers the worker's priority so the front end (HTTP, zenoh, /healthz) keeps the
    CPU it needs while every worker is busy, and BLAS keeps one thread for the process's life
    (each engine call also runs under `policy.single_threaded`: one BLAS thread, the cyclic
    collector paused for the call)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if nice > 0:
        with contextlib.suppress(OSError):
            os.nice(nice)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")


def worker_main(
    conn: Connection,
    limits_json: str,
    nice: int = 0,
    max_rss: float = 512,
    max_growth: float = 0.25,
) -> None:
    """A worker process: warm up, say READY, then answer requests until the pipe closes (or
    its memory stays past its bounds after an answer, see `release_memory`: it retires)."""
    from springline.schemas.service import Limits
    from springline.service.app.operations import answer  # the engine, numpy and BLAS
    from springline.service.app.skill_docs import PREPARERS, prepare

    apply_process_policy(nice)  # after the imports: threadpoolctl limits loaded libraries
    pin_mmap_threshold()

    limits = Limits.model_validate_json(limits_json)
    answer("reproduce", _WARMUP)  # load the solver's lazy imports before the first request
    # what is loaded now lives as long as the process: out of the collector's scans
    gc.collect()
    gc.freeze()
    warm = rss_mib()
    conn.send_bytes(READY)
    while True:
        try:
            request = recv_request(conn)
        except (EOFError, OSError):
            return
        started = time.perf_counter()
        payload = request.payload
        assert isinstance(payload, bytes)  # joined by recv_request
        if request.name in PREPARERS:  # a skill document to validate
            outcome = prepare(request.name, payload, limits)
        else:
            outcome = answer(
                request.name,  # type: ignore[arg-type]  # the pool sends only known names
                payload,
                limits=limits,
                time_limit=request.time_limit,
            )
        seconds = time.perf_counter() - started
        del request, payload
        retiring = release_memory(warm, max_growth, max_rss)
        try:
            send_answer(conn, outcome.status, outcome.body, seconds, retiring)
        except (EOFError, OSError):
            return
        if retiring:
            return
