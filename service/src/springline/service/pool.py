"""The solver pool: one process per core, so no solve ever runs on an event loop.

Each worker process owns one pipe. A slot thread in the parent feeds it one request at a time
and waits at most the time limit plus a grace period; a worker that overruns is killed and
replaced, so a timed-out solve leaves no work behind. `submit` returns a
`concurrent.futures.Future[Outcome]`: the HTTP front end awaits it with `asyncio.wrap_future`,
the zenoh front end replies from its done-callback.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import queue
import signal
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

from springline.schemas.errors import INTERNAL
from springline.schemas.service import Limits, PoolStatus

from .app.problems import OVERLOADED, UNAVAILABLE, OperationError, Outcome, outcome_for

log = logging.getLogger("springline.service.pool")

_READY = b"ready"
_WARMUP = (
    b'{"demonstrations": [{"points": [[0, 0], [0.5, 0.2], [1, 0.1], [1.5, 0.1], [2, 0]]}], '
    b'"constraints": [{"node": 0, "center": [0, 0]}, {"node": 2, "center": [1, 0.2], '
    b'"radius": 0.01}], "obstacles": [{"kind": "sphere", "center": [0.5, -0.3], "radius": 0.1}]}'
)


def _worker_main(conn: Connection, limits_json: str, nice: int = 0) -> None:
    """Worker process: answer (operation, payload, time limit) messages until told to stop.

    `nice` lowers the worker's priority so that the front end (HTTP, zenoh, /healthz) keeps
    the CPU it needs while every worker is busy.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if nice > 0:
        with contextlib.suppress(OSError):
            os.nice(nice)
    from springline.schemas.service import Limits
    from springline.service.app.operations import answer

    limits = Limits.model_validate_json(limits_json)
    answer("reproduce", _WARMUP)  # load the solver's lazy imports before the first request
    conn.send_bytes(_READY)
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        name, payload, time_limit = message
        started = time.perf_counter()
        outcome = answer(name, payload, limits=limits, time_limit=time_limit)
        conn.send((outcome.status, outcome.body, time.perf_counter() - started))


@dataclass(slots=True)
class _Task:
    name: str
    payload: bytes
    time_limit: float
    future: Future[Outcome] = field(default_factory=Future)


class SolverPool:
    """A fixed set of solver processes behind a queue (thread-safe, usable from any thread)."""

    def __init__(
        self,
        workers: int,
        limits: Limits,
        *,
        max_queue: int = 1000,
        grace: float = 0.5,
        nice: int = 0,
        on_solve: Any = None,
    ) -> None:
        self.workers = workers
        self.limits = limits
        self.max_queue = max_queue
        self.grace = grace
        self.nice = nice
        self.on_solve = on_solve
        self._queue: queue.SimpleQueue[_Task | None] = queue.SimpleQueue()
        self._queued = 0
        self._busy = 0
        self._ready = 0
        self._lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._closed = threading.Event()
        # A fork server imports the engine once; workers (and replacements for killed ones)
        # fork from it, single-threaded, in milliseconds.
        self._ctx = mp.get_context("forkserver")
        self._ctx.set_forkserver_preload(["springline.service.app.operations"])
        self.restarts = 0

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> SolverPool:
        """Start every worker (returns at once; `ready` turns true as they come up)."""
        for i in range(self.workers):
            t = threading.Thread(target=self._slot, name=f"springline-solver-{i}", daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def wait_ready(self, timeout: float = 60.0) -> bool:
        """Block until every worker is up (or the timeout passes)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.ready:
                return True
            time.sleep(0.02)
        return self.ready

    def close(self) -> None:
        """Stop the workers; queued requests are answered 503."""
        self._closed.set()
        for _ in self._threads:
            self._queue.put(None)
        for t in self._threads:
            t.join(timeout=5)
        while True:
            try:
                task = self._queue.get_nowait()
            except queue.Empty:
                break
            if task is not None and not task.future.done():
                task.future.set_result(_unavailable("the service is shutting down"))

    def __enter__(self) -> SolverPool:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- state ------------------------------------------------------------------------------

    @property
    def ready(self) -> bool:
        """True once every worker process answers."""
        return self._ready == self.workers and not self._closed.is_set()

    def status(self) -> PoolStatus:
        """Workers, busy workers and queued requests."""
        return PoolStatus(workers=self.workers, busy=self._busy, queued=self._queued)

    @property
    def queue_depth(self) -> int:
        """Requests waiting for a worker."""
        return self._queued

    # -- work ---------------------------------------------------------------------------------

    def submit(self, name: str, payload: bytes, time_limit: float | None = None) -> Future[Outcome]:
        """Queue one operation; the future always resolves to an Outcome (never raises)."""
        limit = (
            self.limits.time_limit
            if time_limit is None
            else min(time_limit, self.limits.time_limit)
        )
        task = _Task(name, payload, limit)
        with self._lock:
            if self._closed.is_set():
                task.future.set_result(_unavailable("the service is shutting down"))
                return task.future
            if self._queued >= self.max_queue:
                task.future.set_result(
                    outcome_for(
                        OperationError.make(
                            503,
                            OVERLOADED,
                            "Overloaded",
                            f"{self._queued} solves are waiting (limit {self.max_queue})",
                        )
                    )
                )
                return task.future
            self._queued += 1
        self._queue.put(task)
        return task.future

    def run(self, name: str, payload: bytes, time_limit: float | None = None) -> Outcome:
        """Submit and wait (for threads that may block)."""
        return self.submit(name, payload, time_limit).result()

    # -- the slot thread ----------------------------------------------------------------------

    def _spawn(self) -> tuple[mp.process.BaseProcess, Connection] | None:
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=_worker_main,
            args=(child, self.limits.model_dump_json(), self.nice),
            daemon=True,
        )
        proc.start()
        child.close()
        while not self._closed.is_set():
            if parent.poll(0.1):
                try:
                    if parent.recv_bytes() == _READY:
                        return proc, parent
                except (EOFError, OSError):
                    break
            if not proc.is_alive():
                break
        _kill(proc, parent)
        return None

    def _slot(self) -> None:
        worker = None
        while not self._closed.is_set():
            if worker is None:
                worker = self._spawn()
                if worker is None:
                    if self._closed.is_set():
                        return
                    log.error("solver worker failed to start; retrying")
                    time.sleep(1.0)
                    continue
                with self._lock:
                    self._ready += 1
            task = self._queue.get()
            if task is None:
                break
            with self._lock:
                self._queued -= 1
            if not task.future.set_running_or_notify_cancel():
                continue
            with self._lock:
                self._busy += 1
            try:
                outcome, healthy = self._run(worker, task)
            finally:
                with self._lock:
                    self._busy -= 1
            task.future.set_result(outcome)
            if not healthy:
                with self._lock:
                    self._ready -= 1
                    self.restarts += 1
                _kill(*worker)
                worker = None
        if worker is not None:
            with self._lock:
                self._ready -= 1
            try:
                worker[1].send(None)
                worker[0].join(timeout=2)
            except (OSError, ValueError):
                pass
            _kill(*worker)

    def _run(
        self, worker: tuple[mp.process.BaseProcess, Connection], task: _Task
    ) -> tuple[Outcome, bool]:
        """Run one task on `worker`; (outcome, worker still usable)."""
        proc, conn = worker
        try:
            conn.send((task.name, task.payload, task.time_limit))
            deadline = task.time_limit + self.grace + 0.1 * task.time_limit
            if not conn.poll(deadline):
                log.warning("%s ran past %.3g s: worker %s killed", task.name, deadline, proc.pid)
                return _timeout(task.time_limit), False
            status, body, seconds = conn.recv()
        except (EOFError, OSError, BrokenPipeError):
            log.error("solver worker %s died during %s", proc.pid, task.name)
            return _crashed(), False
        if self.on_solve is not None:
            self.on_solve(task.name, status, seconds)
        return Outcome(status, body), True


def _kill(proc: mp.process.BaseProcess, conn: Connection) -> None:
    """Stop a worker process for good and close its pipe."""
    if proc.is_alive():
        proc.kill()
    proc.join(timeout=5)
    conn.close()


def _timeout(limit: float) -> Outcome:
    from springline.service.engine import SolverTimeoutError

    return outcome_for(SolverTimeoutError(f"the solve ran past its time limit of {limit:g} s"))


def _unavailable(detail: str) -> Outcome:
    return outcome_for(OperationError.make(503, UNAVAILABLE, "Service unavailable", detail))


def _crashed() -> Outcome:
    detail = "the solver process died during this request; it has been replaced"
    return outcome_for(OperationError.make(500, INTERNAL, "Solver process died", detail))
