"""A solver worker process: its main loop, its process policy and its wire format.

The pool (`pool.py`) starts each worker with one end of a `multiprocessing.Pipe`; the two
sides exchange whole messages with `Connection.send_bytes` / `recv_bytes`:

- request: a header (time limit in seconds, length of the operation's name), the name, the
  request's JSON bytes as they arrived;
- answer: a header (HTTP status, seconds spent in `answer`, whether the worker retires),
  the result or problem JSON.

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

_REQUEST = struct.Struct("!dI")  # time limit, length of the operation's name
_ANSWER = struct.Struct("!Hd?")  # status, seconds spent, retiring
_WARMUP = (
    b'{"demonstrations": [{"points": [[0, 0], [0.5, 0.2], [1, 0.1], [1.5, 0.1], [2, 0]]}], '
    b'"constraints": [{"node": 0, "center": [0, 0]}, {"node": 2, "center": [1, 0.2], '
    b'"radius": 0.01}], "obstacles": [{"kind": "sphere", "center": [0.5, -0.3], "radius": 0.1}]}'
)


@dataclass(frozen=True, slots=True)
class Request:
    """One operation for a worker."""

    name: str
    payload: bytes
    time_limit: float


@dataclass(frozen=True, slots=True)
class Answer:
    """What a worker answered: the status and body of an `Outcome`, and the time it took."""

    status: int
    body: bytes
    seconds: float
    retiring: bool = False


def encode_request(request: Request) -> bytes:
    """The message carrying `request` (front end -> worker)."""
    name = request.name.encode()
    return _REQUEST.pack(request.time_limit, len(name)) + name + request.payload


def decode_request(message: bytes) -> Request:
    """The request a message carries."""
    time_limit, size = _REQUEST.unpack_from(message)
    start = _REQUEST.size
    name = message[start : start + size].decode()
    return Request(name, message[start + size :], time_limit)


def encode_answer(status: int, body: bytes, seconds: float, retiring: bool = False) -> bytes:
    """The message carrying an answer (worker -> front end)."""
    return _ANSWER.pack(status, seconds, retiring) + body


def decode_answer(message: bytes) -> Answer:
    """The answer a message carries."""
    status, seconds, retiring = _ANSWER.unpack_from(message)
    return Answer(status, message[_ANSWER.size :], seconds, retiring)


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
            request = decode_request(conn.recv_bytes())
        except (EOFError, OSError):
            return
        started = time.perf_counter()
        if request.name in PREPARERS:  # a skill document to validate
            outcome = prepare(request.name, request.payload, limits)
        else:
            outcome = answer(
                request.name,  # type: ignore[arg-type]  # the pool sends only known names
                request.payload,
                limits=limits,
                time_limit=request.time_limit,
            )
        seconds = time.perf_counter() - started
        del request
        retiring = release_memory(warm, max_growth, max_rss)
        try:
            conn.send_bytes(encode_answer(outcome.status, outcome.body, seconds, retiring))
        except (EOFError, OSError):
            return
        if retiring:
            return
