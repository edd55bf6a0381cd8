"""The solver pool: one process per core, so no solve ever runs on an event loop.

Each worker process owns one end of a socket pair. The pool lives on an asyncio event
loop (the HTTP server's own, or a thread of its own when there is none): it writes a
request to an idle worker, reads the answer when the socket is readable, and, while any
worker is busy, checks every tenth of a second for one past its deadline; a worker that
overruns its time limit is killed and replaced, so a timed-out solve leaves no work
behind, and a worker that dies is replaced as well. HTTP
handlers on that loop await `solve` (no thread in between); other threads (zenoh
callbacks, skill operations) call `submit`, which returns a `concurrent.futures.Future`
and, when a worker is idle, writes the request to it at once from the calling thread, else
queues it there for the next worker that answers: the loop is not woken (unless the socket
did not take the whole request, or the deadline check is not running yet), for every
wake-up of another thread costs a request ~0.1-0.3 ms on a virtual machine.

Which workers are idle, what waits and what runs is guarded by one lock, so that a thread
can take an idle worker; a worker's socket is written from a thread only under that lock
while the worker is alive (its teardown marks it dead under the lock before the socket
closes).

Messages use multiprocessing's framing (a 4-byte length, or -1 and an 8-byte one): a
request is (time limit, name length, name, payload), an answer (status, seconds, body).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing as mp
import os
import select
import signal
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from springline.schemas.errors import INTERNAL
from springline.schemas.service import Limits, PoolStatus

from .app.problems import OVERLOADED, UNAVAILABLE, OperationError, Outcome, outcome_for
from .settings import available_cores

log = logging.getLogger("springline.service.pool")

_READY = b"ready"
_REQUEST = struct.Struct("!dI")  # time limit, length of the operation's name
_ANSWER = struct.Struct("!Hd")  # status, seconds spent
_WARMUP = (
    b'{"demonstrations": [{"points": [[0, 0], [0.5, 0.2], [1, 0.1], [1.5, 0.1], [2, 0]]}], '
    b'"constraints": [{"node": 0, "center": [0, 0]}, {"node": 2, "center": [1, 0.2], '
    b'"radius": 0.01}], "obstacles": [{"kind": "sphere", "center": [0.5, -0.3], "radius": 0.1}]}'
)


def _worker_main(conn: Connection, limits_json: str, nice: int = 0, spin: float = 0.0) -> None:
    """Worker process: answer requests until the socket closes.

    `nice` lowers the worker's priority so that the front end (HTTP, zenoh, /healthz) keeps
    the CPU it needs while every worker is busy. For `spin` seconds after each answer the
    worker polls for its next request before it blocks (`await_request`).
    Every engine call runs under the service's process policy (one BLAS thread, the garbage
    collector paused: `policy.single_threaded`, applied to the operations in `app.operations`).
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
    poller = select.poll()
    poller.register(conn.fileno(), select.POLLIN)
    while True:
        try:
            await_request(poller, spin)
            message = conn.recv_bytes()
        except (EOFError, OSError):
            return
        time_limit, size = _REQUEST.unpack_from(message)
        start = _REQUEST.size
        name = message[start : start + size].decode()
        payload = message[start + size :]
        started = time.perf_counter()
        outcome = answer(name, payload, limits=limits, time_limit=time_limit)
        seconds = time.perf_counter() - started
        try:
            conn.send_bytes(_ANSWER.pack(outcome.status, seconds) + outcome.body)
        except (EOFError, OSError):
            return


def await_request(poller: select.poll, spin: float) -> None:
    """Poll for the next request for up to `spin` seconds, yielding the CPU to anything
    else that is runnable on it. A CPU left idle between requests loses its warm state:
    on this kind of virtual machine a solve started after a 1 ms idle gap took 0.5-0.7 ms
    longer than one started at once. Under load the next request is already waiting (no
    poll); when nothing comes, the worker blocks in `recv` as before."""
    if spin <= 0:
        return
    end = time.perf_counter() + spin
    while not poller.poll(0):
        if time.perf_counter() >= end:
            return
        os.sched_yield()


def _frame(data: bytes) -> bytes:
    """`data` with multiprocessing's length header (what Connection.recv_bytes reads)."""
    n = len(data)
    if n > 0x7FFFFFFF:
        return struct.pack("!iQ", -1, n) + data
    return struct.pack("!i", n) + data


class _Link(asyncio.Protocol):
    """The pool's end of one worker's socket: frames in, a callback per complete frame."""

    def __init__(self, on_frame: Callable[[bytes], None], on_lost: Callable[[], None]) -> None:
        self.on_frame, self.on_lost = on_frame, on_lost
        self.buffer = bytearray()
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def data_received(self, data: bytes) -> None:
        buf = self.buffer
        buf += data
        while len(buf) >= 4:
            (n,) = struct.unpack_from("!i", buf)
            head = 4
            if n == -1:
                if len(buf) < 12:
                    return
                (n,) = struct.unpack_from("!Q", buf, 4)
                head = 12
            if len(buf) < head + n:
                return
            frame = bytes(buf[head : head + n])
            del buf[: head + n]
            self.on_frame(frame)

    def connection_lost(self, exc: Exception | None) -> None:
        self.on_lost()


@dataclass(slots=True)
class _Task:
    name: str
    payload: bytes
    time_limit: float
    future: Future[Outcome] | asyncio.Future[Outcome]
    deadline: float = 0.0  # monotonic time past which its worker is killed


@dataclass(eq=False, slots=True)
class _Worker:
    proc: mp.process.BaseProcess
    link: _Link
    sock: socket.socket
    task: _Task | None = None
    alive: bool = True


def _resolve(future: Future[Outcome] | asyncio.Future[Outcome], outcome: Outcome) -> None:
    if not future.done():
        future.set_result(outcome)


class SolverPool:
    """A fixed set of solver processes behind a queue, driven by one event loop.

    `submit` and `run` may be called from any thread, `solve` from the pool's loop.
    """

    def __init__(
        self,
        workers: int,
        limits: Limits,
        *,
        max_queue: int = 1000,
        grace: float = 0.5,
        tick: float = 0.1,
        nice: int = 0,
        spin: float = 0.0,
        on_solve: Any = None,
    ) -> None:
        self.workers = workers
        self.limits = limits
        self.max_queue = max_queue
        self.grace = grace
        self.tick = tick
        self.nice = nice
        # With more workers than cores a polling worker would take CPU from a solving one.
        self.spin = spin if workers <= available_cores() else 0.0
        self.on_solve = on_solve
        self.restarts = 0
        self._pending: deque[_Task] = deque()
        self._idle: list[_Worker] = []
        self._live: set[_Worker] = set()
        self._queued = 0  # submitted, not yet on a worker (any thread reads it)
        self._busy = 0
        self._watching = False  # the deadline check is scheduled
        self._lock = threading.Lock()
        self._closed = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._own_thread: threading.Thread | None = None
        self._spawner = ThreadPoolExecutor(max(1, workers), thread_name_prefix="springline-spawn")
        # A fork server imports the engine once; workers (and replacements for killed ones)
        # fork from it, single-threaded, in milliseconds.
        self._ctx = mp.get_context("forkserver")
        self._ctx.set_forkserver_preload(["springline.service.app.operations"])

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self, loop: asyncio.AbstractEventLoop | None = None) -> SolverPool:
        """Start every worker (returns at once; `ready` turns true as they come up), on
        `loop` (which must be running or about to run), else on a loop thread of its own."""
        if loop is None:
            loop = asyncio.new_event_loop()
            self._own_thread = threading.Thread(
                target=loop.run_forever, name="springline-pool", daemon=True
            )
            self._own_thread.start()
        self._loop = loop
        for _ in range(self.workers):
            loop.call_soon_threadsafe(self._respawn)
        return self

    def wait_ready(self, timeout: float = 60.0) -> bool:
        """Block until every worker is up (or the timeout passes); not on the pool's loop."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.ready:
                return True
            time.sleep(0.02)
        return self.ready

    def close(self) -> None:
        """Stop the workers; queued and running requests are answered 503."""
        loop = self._loop
        if self._closed or loop is None:
            self._closed = True
            return
        self._closed = True
        if self._on_loop():
            self._shutdown()
        elif loop.is_running():
            done: Future[None] = Future()

            def shut() -> None:
                try:
                    self._shutdown()
                finally:
                    done.set_result(None)

            loop.call_soon_threadsafe(shut)
            with contextlib.suppress(Exception):
                done.result(timeout=15)
        if self._own_thread is not None:
            loop.call_soon_threadsafe(loop.stop)
            self._own_thread.join(timeout=5)
            loop.close()
        self._spawner.shutdown(wait=False, cancel_futures=True)

    def __enter__(self) -> SolverPool:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- state ------------------------------------------------------------------------------

    @property
    def ready(self) -> bool:
        """True once every worker process answers."""
        return len(self._live) == self.workers and not self._closed

    def status(self) -> PoolStatus:
        """Workers, busy workers and queued requests."""
        return PoolStatus(workers=self.workers, busy=self._busy, queued=self._queued)

    @property
    def queue_depth(self) -> int:
        """Requests waiting for a worker."""
        return self._queued

    # -- work ---------------------------------------------------------------------------------

    def _limit(self, time_limit: float | None) -> float:
        tl = self.limits.time_limit
        return tl if time_limit is None else min(time_limit, tl)

    def _admit(self) -> Outcome | None:
        """Count one more queued request, or the refusal when that is not possible."""
        with self._lock:
            if self._closed or self._loop is None:
                return _unavailable("the service is shutting down")
            if self._queued >= self.max_queue:
                detail = f"{self._queued} solves are waiting (limit {self.max_queue})"
                return outcome_for(OperationError.make(503, OVERLOADED, "Overloaded", detail))
            self._queued += 1
        return None

    def submit(self, name: str, payload: bytes, time_limit: float | None = None) -> Future[Outcome]:
        """Queue one operation (from any thread); the future always resolves to an Outcome."""
        future: Future[Outcome] = Future()
        refused = self._admit()
        if refused is not None:
            future.set_result(refused)
            return future
        task = _Task(name, payload, self._limit(time_limit), future)
        assert self._loop is not None
        if self._on_loop():
            self._enqueue(task)
        elif not self._hand_over(task):
            try:
                self._loop.call_soon_threadsafe(self._enqueue, task)
            except RuntimeError:  # the loop has closed
                self._unqueue()
                future.set_result(_unavailable("the service is shutting down"))
        return future

    async def solve(self, name: str, payload: bytes, time_limit: float | None = None) -> Outcome:
        """Run one operation, awaited on the pool's own loop (else through `submit`)."""
        if not self._on_loop():
            return await asyncio.wrap_future(self.submit(name, payload, time_limit))
        refused = self._admit()
        if refused is not None:
            return refused
        assert self._loop is not None
        future: asyncio.Future[Outcome] = self._loop.create_future()
        self._enqueue(_Task(name, payload, self._limit(time_limit), future))
        return await future

    def run(self, name: str, payload: bytes, time_limit: float | None = None) -> Outcome:
        """Submit and wait (for threads that may block; never on the pool's loop)."""
        return self.submit(name, payload, time_limit).result()

    # -- any thread -------------------------------------------------------------------------

    def _on_loop(self) -> bool:
        try:
            return asyncio.get_running_loop() is self._loop
        except RuntimeError:
            return False

    def _unqueue(self) -> None:
        """One admitted request has left the queue (to a worker, or refused)."""
        with self._lock:
            self._queued -= 1

    def _hand_over(self, task: _Task) -> bool:
        """From a thread: write `task` to an idle worker at once when nothing waits before
        it, else queue it behind what waits (the next worker to answer or to start takes
        it: each calls `_dispatch` after joining the idle ones under the lock). The loop is
        woken only to write what the socket did not take, or to start the deadline check.
        False: the pool is closed."""
        # Built outside the lock when a worker looks idle (read unlocked: only a hint).
        data = _request(task) if self._idle and not self._pending else b""
        sent = 0
        with self._lock:  # an idle worker is alive, and its socket open, while this is held
            if self._closed:
                return False
            if self._pending or not self._idle:
                self._pending.append(task)
                return True
            if not data:  # a worker became idle since the hint
                data = _request(task)
            worker = self._idle.pop()
            self._queued -= 1
            watch = self._assign(worker, task)
            task.future.set_running_or_notify_cancel()  # type: ignore[union-attr]  # not shared
            with contextlib.suppress(OSError):  # full, or broken: the loop's write tells
                sent = worker.sock.send(data)
        if sent < len(data) or watch:
            assert self._loop is not None
            with contextlib.suppress(RuntimeError):  # the loop has closed: shutdown answered
                self._loop.call_soon_threadsafe(self._started, worker, task, data[sent:], watch)
        return True

    def _allowed(self, task: _Task) -> float:
        """Seconds a task may run before its worker is killed: its limit, 10% and the grace."""
        return task.time_limit * 1.1 + self.grace

    def _assign(self, worker: _Worker, task: _Task) -> bool:
        """Under the lock: `task` runs on `worker` from now; True when the deadline check
        must be started."""
        task.deadline = time.monotonic() + self._allowed(task)
        worker.task = task
        self._busy += 1
        watch, self._watching = not self._watching, True
        return watch

    # -- on the loop ------------------------------------------------------------------------

    def _enqueue(self, task: _Task) -> None:
        with self._lock:
            closed = self._closed
            if closed:
                self._queued -= 1
            else:
                self._pending.append(task)
        if closed:
            _resolve(task.future, _unavailable("the service is shutting down"))
            return
        self._dispatch()

    def _dispatch(self) -> None:
        while True:
            with self._lock:
                if not (self._idle and self._pending):
                    return
                task = self._pending.popleft()
                self._queued -= 1
                fut = task.future
                if isinstance(fut, Future):
                    if not fut.set_running_or_notify_cancel():
                        continue
                elif fut.done():  # an awaiting handler went away
                    continue
                worker = self._idle.pop()
                watch = self._assign(worker, task)
            self._started(worker, task, _request(task), watch)

    def _started(self, worker: _Worker, task: _Task, data: bytes, watch: bool) -> None:
        """Write what remains of `task`'s request to its worker (unless the worker has
        answered it, or died, already); start the deadline check if asked to."""
        assert self._loop is not None
        if watch:
            self._loop.call_later(self.tick, self._watch)
        if data and worker.task is task and worker.alive:
            assert worker.link.transport is not None
            worker.link.transport.write(data)

    def _watch(self) -> None:
        """Kill every worker past its task's deadline; run again while any is busy."""
        now = time.monotonic()
        for worker in list(self._live):
            task = worker.task
            if task is not None and worker.alive and now >= task.deadline:
                self._overran(worker)
        with self._lock:  # decided under the lock: a thread may start a new check after it
            again = self._watching = self._busy > 0
        if again:
            assert self._loop is not None
            self._loop.call_later(self.tick, self._watch)

    def _finish(self, worker: _Worker) -> _Task | None:
        """Take the worker's task off it, if it has one."""
        with self._lock:
            task, worker.task = worker.task, None
            if task is not None:
                self._busy -= 1
        return task

    def _stop(self, worker: _Worker, outcome: Outcome) -> None:
        """Kill a worker for good, answering its task (if any) with `outcome`."""
        with self._lock:
            worker.alive = False  # before its socket can close: no thread writes to it now
        task = self._finish(worker)
        if task is not None:
            _resolve(task.future, outcome)
        if worker.link.transport is not None:
            worker.link.transport.abort()
        with contextlib.suppress(Exception):
            worker.proc.kill()

    def _answered(self, worker: _Worker, frame: bytes) -> None:
        if worker.task is None or not worker.alive:
            return
        task = self._finish(worker)
        assert task is not None
        status, seconds = _ANSWER.unpack_from(frame)
        # In order of who waits: the worker for queued work, the caller for its answer
        # (a zenoh reply leaves from inside `_resolve`), then the metrics.
        with self._lock:
            self._idle.append(worker)
        self._dispatch()
        _resolve(task.future, Outcome(status, frame[_ANSWER.size :]))
        if self.on_solve is not None:
            self.on_solve(task.name, status, seconds)

    def _overran(self, worker: _Worker) -> None:
        task = worker.task
        assert task is not None
        allowed = self._allowed(task)
        log.warning("%s ran past %.3g s: worker %s killed", task.name, allowed, worker.proc.pid)
        self._retire(worker, _timeout(task.time_limit))

    def _lost(self, worker: _Worker) -> None:
        if not worker.alive:
            return
        if worker.task is not None:
            log.error("solver worker %s died during %s", worker.proc.pid, worker.task.name)
        self._retire(worker, _crashed())

    def _retire(self, worker: _Worker, outcome: Outcome) -> None:
        """Take a worker out for good (answering its task with `outcome`); replace it.
        The pool's counts change before the task is answered, so that whoever it wakes sees
        the pool one worker short (not ready) and the restart counted."""
        self._live.discard(worker)
        with self._lock:
            if worker in self._idle:
                self._idle.remove(worker)
        if not self._closed:
            self.restarts += 1
        self._stop(worker, outcome)
        with contextlib.suppress(RuntimeError):  # the spawner has shut down
            self._spawner.submit(worker.proc.join, 5)
        if not self._closed:
            self._respawn()

    def _respawn(self) -> None:
        """Start one worker in the background; it joins the pool when it answers."""
        if self._closed:
            return
        assert self._loop is not None
        loop = self._loop
        started = loop.run_in_executor(self._spawner, self._spawn)

        def attach(f: asyncio.Future) -> None:
            got = None if f.cancelled() or f.exception() else f.result()
            if got is None:
                if not self._closed:
                    log.error("solver worker failed to start; retrying")
                    loop.call_later(1.0, self._respawn)
                return
            if self._closed:
                _kill(*got)
                return
            loop.create_task(self._connect(*got))

        started.add_done_callback(attach)

    async def _connect(self, proc: mp.process.BaseProcess, conn: Connection) -> None:
        sock = socket.socket(fileno=os.dup(conn.fileno()))
        conn.close()
        holder: list[_Worker] = []
        link = _Link(lambda f: self._answered(holder[0], f), lambda: self._lost(holder[0]))
        worker = _Worker(proc, link, sock)
        holder.append(worker)
        assert self._loop is not None
        try:
            await self._loop.create_connection(lambda: link, sock=sock)
        except OSError:
            log.exception("could not attach solver worker %s; replacing it", proc.pid)
            sock.close()
            await asyncio.get_running_loop().run_in_executor(self._spawner, _kill_proc, proc)
            self._respawn()
            return
        if self._closed:
            self._stop(worker, _unavailable("the service is shutting down"))
            _kill_proc(proc)
            return
        self._live.add(worker)
        with self._lock:
            self._idle.append(worker)
        self._dispatch()

    def _spawn(self) -> tuple[mp.process.BaseProcess, Connection] | None:
        """A new worker process, once it has said it is ready (on a spawner thread)."""
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=_worker_main,
            args=(child, self.limits.model_dump_json(), self.nice, self.spin),
            daemon=True,
        )
        proc.start()
        child.close()
        while not self._closed:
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

    def _shutdown(self) -> None:
        """On the loop: refuse what waits and what runs, kill every worker (what they were
        doing is answered already, and a socket closed from a blocked loop would not reach
        them before the next turn of the loop)."""
        with self._lock:
            pending = list(self._pending)
            self._pending.clear()
            self._queued -= len(pending)
            self._idle.clear()
        for task in pending:
            _resolve(task.future, _unavailable("the service is shutting down"))
        workers = list(self._live)
        for w in workers:
            self._stop(w, _unavailable("the service is shutting down"))
        self._live.clear()
        for w in workers:
            _kill_proc(w.proc)


def _request(task: _Task) -> bytes:
    """The framed request message for `task`."""
    name = task.name.encode()
    return _frame(_REQUEST.pack(task.time_limit, len(name)) + name + task.payload)


def _kill_proc(proc: mp.process.BaseProcess) -> None:
    """Stop a worker process for good."""
    if proc.is_alive():
        proc.kill()
    proc.join(timeout=5)


def _kill(proc: mp.process.BaseProcess, conn: Connection) -> None:
    """Stop a worker process for good and close its pipe."""
    _kill_proc(proc)
    conn.close()


def _timeout(limit: float) -> Outcome:
    from springline.engine import SolverTimeoutError

    return outcome_for(SolverTimeoutError(f"the solve ran past its time limit of {limit:g} s"))


def _unavailable(detail: str) -> Outcome:
    return outcome_for(OperationError.make(503, UNAVAILABLE, "Service unavailable", detail))


def _crashed() -> Outcome:
    detail = "the solver process died during this request; it has been replaced"
    return outcome_for(OperationError.make(500, INTERNAL, "Solver process died", detail))
