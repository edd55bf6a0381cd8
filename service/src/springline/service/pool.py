"""The solver pool: worker processes behind one queue, with deadlines and replacements.

Every solve runs in a worker process (`worker.py`), never on an event loop, so `/healthz`
answers while every worker is busy. Each worker is served by a thread of its own in the
front end (its feeder), which takes the next request from the shared queue, sends it
through the worker's pipe and waits for the answer no longer than the request's time limit
(plus 10 % and a grace): past that the worker is killed and the request answered 503
`timeout`; a worker that dies is answered 500. Either way the feeder starts a replacement.

Callers anywhere get the `Outcome`: `submit` (any thread) returns a
`concurrent.futures.Future`, `run` waits for it, `solve` awaits it on any event loop.
A caller that gives up (`abandon`, a cancelled `solve`, an `Abandonable` scope) frees what
it held at once: a queued request leaves the queue (its place and its payload), a running
one has its worker killed and replaced, so the next request does not wait for a result no
one will read. A worker whose memory stays past its bound after a solve is replaced too.
The standard library's pools do not fit: `ProcessPoolExecutor` cannot kill one task (a
killed worker breaks the whole pool) and `multiprocessing.Pool` cannot either.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import queue
import threading
import time
import weakref
from collections.abc import Callable
from concurrent.futures import CancelledError, Future, InvalidStateError
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess

from springline.schemas.errors import INTERNAL
from springline.schemas.service import Limits, PoolStatus

from . import forkserver
from .app.problems import (
    ABANDONED,
    ABANDONED_STATUS,
    OVERLOADED,
    UNAVAILABLE,
    OperationError,
    Outcome,
    outcome_for,
    timeout_problem,
)
from .memory import Activity
from .worker import (
    READY,
    Payload,
    Request,
    payload_size,
    recv_answer,
    send_request,
    worker_main,
)

log = logging.getLogger("springline.service.pool")

LARGE_PAYLOAD = 256 * 1024
"""Payloads from this size on count as large requests for the front end's heap trimmer."""


@dataclass(slots=True, weakref_slot=True)
class _Task:
    request: Request | None  # None once dropped (abandoned while queued)
    future: Future[Outcome]
    taken: bool = False  # on a worker, or dropped: no longer counted as queued
    abandoned: bool = False  # its caller gave up while it ran


@dataclass(eq=False, slots=True)
class _Slot:
    """One worker process and what it is doing (read by its feeder and by `close`)."""

    index: int
    proc: BaseProcess | None = None
    conn: Connection | None = None
    task: _Task | None = None
    thread: threading.Thread | None = None


class SolverPool:
    """A fixed number of solver processes behind a queue (see the module's docstring)."""

    def __init__(
        self,
        workers: int,
        limits: Limits,
        *,
        max_queue: int = 1000,
        grace: float = 0.5,
        nice: int = 0,
        max_rss: int = 512,
        max_growth: float = 0.25,
        on_solve: Callable[[str, int, float], None] | None = None,
        activity: Activity | None = None,
    ) -> None:
        self.workers = workers
        self.limits = limits
        self.max_queue = max_queue
        self.grace = grace
        self.nice = nice
        self.max_rss = max_rss
        self.max_growth = max_growth
        self.on_solve = on_solve
        self.activity = activity  # told of large payloads (the front end's heap trimmer)
        self.restarts = 0
        self.recycled = 0  # workers replaced for their memory
        self.abandoned = 0  # requests whose callers gave up
        self._slots = [_Slot(i) for i in range(workers)]
        self._tasks: queue.SimpleQueue[_Task | None] = queue.SimpleQueue()
        self._lock = threading.Lock()  # guards the counts, the slots' tasks and `_closed`
        self._queued = 0  # admitted, not yet on a worker
        self._busy = 0
        self._up = 0  # workers that have said they are ready
        self._closed = False
        # A fork server imports the engine once; workers (and replacements for killed ones)
        # fork from it, single-threaded, in milliseconds.
        self._ctx = forkserver.context()

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> SolverPool:
        """Start every worker in the background; `ready` turns true once all have come up."""
        for slot in self._slots:
            name = f"springline-feeder-{slot.index}"
            slot.thread = threading.Thread(target=self._feed, args=(slot,), name=name, daemon=True)
            slot.thread.start()
        return self

    def wait_ready(self, timeout: float = 60.0) -> bool:
        """Block until every worker is up (or the timeout passes)."""
        deadline = time.monotonic() + timeout
        while not self.ready and time.monotonic() < deadline:
            time.sleep(0.02)
        return self.ready

    def close(self) -> None:
        """Stop the workers; queued and running requests are answered 503."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            running = [slot.task for slot in self._slots if slot.task is not None]
            procs = [slot.proc for slot in self._slots if slot.proc is not None]
        shutting_down = _unavailable("the service is shutting down")
        while True:
            try:
                task = self._tasks.get_nowait()
            except queue.Empty:
                break
            if task is not None:
                self._unqueue()
                _resolve(task.future, shutting_down)
        for task in running:
            _resolve(task.future, shutting_down)
        for proc in procs:  # each feeder then sees its pipe close, and joins its process
            with contextlib.suppress(Exception):
                proc.kill()
        for _ in self._slots:
            self._tasks.put(None)  # wakes every feeder waiting for work
        for slot in self._slots:
            if slot.thread is not None:
                slot.thread.join(timeout=10)

    def __enter__(self) -> SolverPool:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- state ------------------------------------------------------------------------------

    @property
    def ready(self) -> bool:
        """True once every worker process answers."""
        return self._up == self.workers and not self._closed

    @property
    def serving(self) -> bool:
        """True once a worker answers: solves are served (the queue holds what the workers
        still starting cannot take yet)."""
        return self._up > 0 and not self._closed

    def status(self) -> PoolStatus:
        """Workers, busy workers and queued requests."""
        return PoolStatus(workers=self.workers, busy=self._busy, queued=self._queued, up=self._up)

    @property
    def queue_depth(self) -> int:
        """Requests waiting for a worker."""
        return self._queued

    # -- work -------------------------------------------------------------------------------

    def submit(
        self, name: str, payload: Payload, time_limit: float | None = None
    ) -> Future[Outcome]:
        """Queue one operation (from any thread); the future always resolves to an Outcome.
        `payload` is the request's JSON, whole or in parts (e.g. an HTTP body's chunks: the
        worker joins them, the front end never copies a document to do so)."""
        future: Future[Outcome] = Future()
        most = self.limits.time_limit
        limit = most if time_limit is None else min(time_limit, most)
        with self._lock:
            if self._closed:
                refusal: Outcome | None = _unavailable("the service is shutting down")
            elif self._queued >= self.max_queue:
                detail = f"{self._queued} solves are waiting (limit {self.max_queue})"
                refusal = outcome_for(OperationError.make(503, OVERLOADED, "Overloaded", detail))
            else:
                refusal = None
                self._queued += 1
                task = _Task(Request(name, payload, limit), future)
                self._tasks.put(task)
        if refusal is not None:
            future.set_result(refusal)
            return future
        # a weak reference: a callback holding the task (which holds the future) would make
        # a cycle keeping the payload and the answer (megabytes each) until the cyclic
        # collector runs, which it rarely does once the process has warmed up
        ref = weakref.ref(task)
        future.add_done_callback(lambda f: self._dropped(ref()) if f.cancelled() else None)
        activity = self.activity
        if activity is not None and payload_size(payload) >= LARGE_PAYLOAD:
            activity.begin()
            future.add_done_callback(lambda _: activity.end())
        return future

    def abandon(self, future: Future[Outcome]) -> None:
        """The caller of `future` has gone: a queued request is dropped from the queue (its
        place freed now), a running one has its worker killed (and replaced)."""
        if future.cancel():  # still queued: `_dropped` frees its place
            return
        proc = None
        with self._lock:
            for slot in self._slots:
                task = slot.task
                if task is not None and task.future is future and not task.abandoned:
                    task.abandoned = True
                    self.abandoned += 1
                    proc = slot.proc
                    break
        if proc is not None:  # its feeder sees the pipe close and replaces the worker
            with contextlib.suppress(Exception):
                proc.kill()

    def _dropped(self, task: _Task | None) -> None:
        """A queued request was cancelled: out of the count, its payload released."""
        with self._lock:
            if task is None or task.taken:
                return
            task.taken = True
            task.request = None
            self._queued -= 1
            self.abandoned += 1

    def run(self, name: str, payload: Payload, time_limit: float | None = None) -> Outcome:
        """Submit and wait (for threads that may block; never on an event loop)."""
        return self.submit(name, payload, time_limit).result()

    async def solve(self, name: str, payload: Payload, time_limit: float | None = None) -> Outcome:
        """Submit and await, on any event loop; a cancelled caller abandons the request."""
        future = self.submit(name, payload, time_limit)
        try:
            return await asyncio.wrap_future(future)
        except asyncio.CancelledError:
            self.abandon(future)
            raise

    # -- a worker's feeder thread -------------------------------------------------------------

    def _feed(self, slot: _Slot) -> None:
        """Keep a worker up and hand it one request after the other until the pool closes."""
        while not self._closed:
            if slot.proc is None and not self._spawn(slot):
                if not self._closed:
                    log.error("solver worker failed to start; retrying")
                    time.sleep(1.0)
                continue
            # a request its worker died before receiving goes to the replacement
            task = slot.task or self._take(slot)
            if task is not None:
                self._run(slot, task)
                del task  # wait for the next request holding nothing of this one
        self._retire(slot, None)

    def _take(self, slot: _Slot) -> _Task | None:
        """The next request, now on `slot`'s worker; None when there is none to run (the
        pool closed, the request was cancelled, or the idle worker died and was retired)."""
        try:
            task = self._tasks.get(timeout=1.0)
        except queue.Empty:  # idle: check that the worker is still there
            if slot.proc is not None and not slot.proc.is_alive():
                log.error("idle solver worker %s died", slot.proc.pid)
                self._retire(slot, None)
            return None
        if task is None:
            return None
        with self._lock:
            if task.taken:  # dropped while it waited
                return None
            task.taken = True
            self._queued -= 1
            if self._closed:
                refusal: Outcome | None = _unavailable("the service is shutting down")
            elif not task.future.set_running_or_notify_cancel():
                # its caller has gone: cancelled between the queue and here, after `_dropped`
                # found it taken (so not counted there)
                self.abandoned += 1
                return None
            else:
                refusal = None
                slot.task = task
                self._busy += 1
        if refusal is not None:
            _resolve(task.future, refusal)
            return None
        return task

    def _run(self, slot: _Slot, task: _Task) -> None:
        """Send `task` to the worker and answer it: its result, or 503 past its deadline
        (the worker killed), or 500 when the worker died during it. A worker found dead
        before it had the request is retired and `task` left on the slot for the next."""
        request, conn = task.request, slot.conn
        assert conn is not None and request is not None
        allowed = request.time_limit * 1.1 + self.grace
        deadline = time.monotonic() + allowed
        try:
            send_request(conn, request)  # the idle worker waits in recv_bytes
        except OSError:
            pid = slot.proc.pid if slot.proc is not None else None
            if task.abandoned:  # killed for its caller before it had the request
                self._retire(slot, abandoned_outcome())
                return
            log.error("solver worker %s died while idle", pid)
            self._retire(slot, None, keep_task=True)
            return
        try:
            if not conn.poll(max(0.0, deadline - time.monotonic())):
                pid = slot.proc.pid if slot.proc is not None else None
                log.warning("%s ran past %.3g s: worker %s killed", request.name, allowed, pid)
                self._retire(slot, _timeout(request.time_limit))
                return
            answer = recv_answer(conn)
        except (EOFError, OSError):
            pid = slot.proc.pid if slot.proc is not None else None
            if task.abandoned:
                log.info("%s abandoned by its caller: worker %s replaced", request.name, pid)
                self._retire(slot, abandoned_outcome())
                return
            if not self._closed:
                log.error("solver worker %s died during %s", pid, request.name)
            self._retire(slot, _crashed())
            return
        with self._lock:
            slot.task = None
            self._busy -= 1
        _resolve(task.future, Outcome(answer.status, answer.body))
        if self.on_solve is not None:
            self.on_solve(request.name, answer.status, answer.seconds)
        if answer.retiring:  # its memory stayed past the bound: a fresh worker takes over
            log.info(
                "solver worker %s past its memory bound: replaced", slot.proc and slot.proc.pid
            )
            with self._lock:
                self.recycled += 1
            self._retire(slot, None)

    def _spawn(self, slot: _Slot) -> bool:
        """Start a worker for `slot` and wait until it says it is ready (False: it did not,
        or the pool closed meanwhile)."""
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=worker_main,
            args=(child, self.limits.model_dump_json(), self.nice, self.max_rss, self.max_growth),
            name=f"springline-solver-{slot.index}",
            daemon=True,
        )
        proc.start()
        child.close()
        while not self._closed:
            up = wait([parent, proc.sentinel], timeout=0.5)
            if parent in up:
                with contextlib.suppress(EOFError, OSError):
                    if parent.recv_bytes() == READY:
                        with self._lock:
                            if not self._closed:
                                slot.proc, slot.conn = proc, parent
                                self._up += 1
                                return True
                break
            if up:  # the process has exited
                break
        _stop(proc, parent)
        return False

    def _retire(self, slot: _Slot, outcome: Outcome | None, *, keep_task: bool = False) -> None:
        """Take `slot`'s worker out for good, answering its request (if any, unless
        `keep_task`) with `outcome` (503 once the pool is closing). The counts change before
        the request is answered, so whoever it wakes sees the pool a worker short and the
        restart counted."""
        with self._lock:
            task = None
            if not keep_task or self._closed:
                task, slot.task = slot.task, None
            proc, conn, slot.proc, slot.conn = slot.proc, slot.conn, None, None
            if task is not None:
                self._busy -= 1
            if proc is not None:
                self._up -= 1
                if not self._closed:
                    self.restarts += 1
            closed = self._closed
        if task is not None:
            if closed or outcome is None:
                outcome = _unavailable("the service is shutting down")
            _resolve(task.future, outcome)
        if proc is not None and conn is not None:
            _stop(proc, conn)

    def _unqueue(self) -> None:
        with self._lock:
            self._queued -= 1


def _resolve(future: Future[Outcome], outcome: Outcome) -> None:
    """Answer a caller once (a second answer, or one for a cancelled caller, is dropped)."""
    with contextlib.suppress(InvalidStateError):
        future.set_result(outcome)


def _stop(proc: BaseProcess, conn: Connection) -> None:
    """Kill a worker process, wait for it and close its pipe."""
    with contextlib.suppress(Exception):
        if proc.is_alive():
            proc.kill()
        proc.join(timeout=5)
    conn.close()


def _timeout(limit: float) -> Outcome:
    # the document of the engine's SolverTimeoutError, without importing the engine here
    doc = timeout_problem(f"the solve ran past its time limit of {limit:g} s")
    return Outcome(doc.status, doc.model_dump_json(exclude_none=True).encode())


def _unavailable(detail: str) -> Outcome:
    return outcome_for(OperationError.make(503, UNAVAILABLE, "Service unavailable", detail))


def abandoned_outcome() -> Outcome:
    detail = "the client gave up on this request; its solve was stopped"
    return outcome_for(
        OperationError.make(ABANDONED_STATUS, ABANDONED, "Request abandoned", detail)
    )


class Abandonable:
    """Solves for one caller who may give up (an HTTP client that disconnects): `run` is a
    blocking `SolverPool.run` for a worker thread; `abandon` (from any thread) abandons
    every request made through it, now and later, and `run` then returns at once."""

    def __init__(self, pool: SolverPool) -> None:
        self.pool = pool
        self._lock = threading.Lock()
        self._futures: list[Future[Outcome]] = []
        self._gone = False

    def run(self, name: str, payload: Payload, time_limit: float | None = None) -> Outcome:
        """Submit and wait; the abandoned outcome (499) once the caller has gone."""
        future = self.pool.submit(name, payload, time_limit)
        with self._lock:
            self._futures.append(future)
            gone = self._gone
        if gone:
            self.pool.abandon(future)
        try:
            return future.result()
        except CancelledError:
            return abandoned_outcome()

    def abandon(self) -> None:
        """The caller has gone: abandon its requests."""
        with self._lock:
            self._gone = True
            futures = list(self._futures)
        for future in futures:
            self.pool.abandon(future)


def _crashed() -> Outcome:
    detail = "the solver process died during this request; it has been replaced"
    return outcome_for(OperationError.make(500, INTERNAL, "Solver process died", detail))
