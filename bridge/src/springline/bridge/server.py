"""The bridge process: zenoh queryables `execute`, `plan`, `cancel` for one robot.

`execute` plans (IK + time law) and, unless `dry_run`, streams the plan to the driver on a
dedicated thread; `plan` only plans. Both reply with the `Plan` or a problem document
(`reply_err`, `application/problem+json`). Motion is refused while no robot is alive, while
the emergency stop is latched, or while another execution runs on the same robot. `estop`
latches from any payload and clears on `{"reset": true}`, unless an execution still runs or
the arm still moves. Status goes out on `.../status`; the bridge's liveliness token is
`springline/v1/alive/bridge/<robot>`.

Control never waits behind work: `cancel` is answered on its own thread and `estop` on its
subscriber's; planning runs `plan_workers` at a time, each with its own robot model, with at
most `plan_queue` more waiting (beyond that `busy` at once), at most `max_nodes` nodes
(`too-large`) and `plan_timeout` seconds (`plan-timeout`; the late plan is dropped and its
model replaced, so the next request is not blocked behind it). No query is handled on the
zenoh callback thread (ROBOTICS.md 1.3).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh
from pydantic import BaseModel, ValidationError

from springline.schemas.errors import TYPE_BASE, ErrorItem, ProblemDocument, validation_problem
from springline.schemas.robot import (
    CancelRequest,
    ExecuteRequest,
    Plan,
    Status,
    StoredReproductionRef,
)

from .drivers.base import Driver
from .estop import RESET_KEY_ONLY_REFUSAL, estop_intent
from .keys import CANCEL, ESTOP, ESTOP_RESET, EXECUTE, PLAN, PLANS, STATUS, alive_key, robot_key
from .keys import skill_reproduction_key as _skill_key
from .model import RobotModel
from .planner import PLANNING_TITLES, PlannedExecution, PlanningError, plan_execution
from .stream import Execution, StreamOptions

MOVING_SPEED = 1e-3
"""Measured joint speed (rad/s, any joint) above which the arm counts as moving."""

PROBLEM_JSON = zenoh.Encoding("application/problem+json")
"""The encoding of every refusal (RFC 9457)."""

Handler = Callable[[bytes], BaseModel | dict[str, Any]]
"""A control query handler: request payload in, reply model (or JSON-able dict) out; raises
Refusal."""
PlanHandler = Callable[[bytes, RobotModel, Callable[[], bool]], BaseModel]
"""A planning handler: payload, its own robot model and `claim` (True when the answer is still
wanted: call it before any side effect, such as starting motion)."""


class Refusal(Exception):
    """A request the bridge refuses: carries its problem document."""

    def __init__(self, problem: ProblemDocument) -> None:
        super().__init__(problem.detail)
        self.problem = problem


def problem(kind: str, title: str, status: int, detail: str, loc: list | None = None) -> Refusal:
    """A refusal of type `<base>/<kind>` (with one located error when `loc` is given)."""
    errors = [ErrorItem(loc=loc, msg=detail)] if loc is not None else []
    return Refusal(
        ProblemDocument(
            type=TYPE_BASE + kind, title=title, status=status, detail=detail, errors=errors
        )
    )


@dataclass(frozen=True)
class BridgeOptions:
    """Stream options (with the supervision bounds every Plan reports), how long to wait for
    the service to resolve a stored reproduction, and the planning limits (see the module)."""

    stream: StreamOptions = field(default_factory=StreamOptions)
    store_timeout: float = 5.0
    max_nodes: int = 20_000
    plan_timeout: float = 10.0
    plan_workers: int = 1
    plan_queue: int = 2
    estop_reset_key_only: bool = False


class Bridge:
    """Serves one robot through one driver on an open zenoh session."""

    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        driver: Driver,
        options: BridgeOptions | None = None,
        robot_id: str | None = None,
    ) -> None:
        self.session = session
        # `robot` is the model (jaco2); `robot_id` the arm's name in the keys (default: robot)
        self.model_name = robot
        self.robot_name = robot_id or robot
        # Pinocchio data is not thread-safe: every planning worker (a model from `_models`)
        # and streaming (its own thread) each get their own model.
        self.opts = options or BridgeOptions()
        self.model = RobotModel(robot)  # read-only here: nq, rest, joint names
        self._stream_model = RobotModel(robot)
        self._models: queue.SimpleQueue[RobotModel] = queue.SimpleQueue()
        for _ in range(self.opts.plan_workers):
            self._models.put(RobotModel(robot))
        self._plan_slots = threading.BoundedSemaphore(self.opts.plan_workers + self.opts.plan_queue)
        self.driver = driver
        self.estop = threading.Event()
        self._lock = threading.Lock()
        self._current: Execution | None = None
        self._thread: threading.Thread | None = None
        self._ids = itertools.count(1)
        self._prefix = f"{os.getpid():x}"
        self._status_seq = itertools.count(1)
        self._command_seq = itertools.count(1)
        self._plan_seq = itertools.count(1)
        self._control = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bridge-control")
        # Real-time priority and express, like the commands: the `planned` status that
        # announces an execution to the mock robot must not be overtaken by its first command.
        self._status_pub = session.declare_publisher(
            robot_key(self.robot_name, STATUS),
            encoding=zenoh.Encoding.APPLICATION_JSON,
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )
        self._plans_pub = session.declare_publisher(
            robot_key(self.robot_name, PLANS), encoding=zenoh.Encoding.APPLICATION_JSON
        )
        self._queryables = [
            session.declare_queryable(
                robot_key(self.robot_name, name), self._dispatch(name), complete=True
            )
            for name in (EXECUTE, PLAN, CANCEL)
        ]
        self._estop_subs = [
            session.declare_subscriber(
                robot_key(self.robot_name, ESTOP), self._estop_handler(False)
            ),
            session.declare_subscriber(
                robot_key(self.robot_name, ESTOP_RESET), self._estop_handler(True)
            ),
        ]
        self._token = session.liveliness().declare_token(alive_key("bridge", self.robot_name))
        self.publish_status(Status(robot=self.robot_name, state="idle", message="bridge ready"))

    # -- zenoh plumbing ---------------------------------------------------------------------

    def _dispatch(self, name: str) -> Callable[[zenoh.Query], None]:
        if name == CANCEL:
            return lambda query: self._control.submit(self._answer, query, self._cancel)
        handler = {EXECUTE: self._execute, PLAN: self._plan}[name]
        return lambda query: self._admit(query, handler)

    def _admit(self, query: zenoh.Query, handler: PlanHandler) -> None:
        """Start a planning thread for `query`, or refuse at once (`busy`) when all are taken."""
        if not self._plan_slots.acquire(blocking=False):
            slots = self.opts.plan_workers + self.opts.plan_queue
            busy = problem(
                "busy",
                "Planner busy",
                503,
                f"{slots} plans are running or waiting on {self.robot_name}; try again later",
            )
            with query:
                _reply_err(query, busy.problem)
            return
        reply = _Reply(query)
        threading.Thread(
            target=self._answer_plan, args=(reply, handler), name="bridge-plan", daemon=True
        ).start()

    def _answer_plan(self, reply: _Reply, handler: PlanHandler) -> None:
        """Plan on a model of the pool within `plan_timeout` (the timer answers otherwise)."""
        timer = threading.Timer(self.opts.plan_timeout, self._plan_timed_out, (reply,))
        timer.daemon = True
        timer.start()
        try:
            model = self._models.get()
            if not reply.take_model(model):  # timed out while waiting: leave the model
                self._models.put(model)
                return
            payload = reply.query.payload
            try:
                outcome: BaseModel | ProblemDocument = handler(
                    payload.to_bytes() if payload is not None else b"", model, reply.claim
                )
            except Refusal as exc:
                outcome = exc.problem
            except Exception as exc:  # report, never leave the querier waiting
                outcome = _internal(exc)
            if reply.claim():  # also True when the handler claimed it on this thread
                reply.send(outcome)
                self._models.put(model)
            # else: timed out and answered; the timer put a fresh model in this one's place
        finally:
            timer.cancel()
            self._plan_slots.release()

    def _plan_timed_out(self, reply: _Reply) -> None:
        if not reply.claim():
            return
        doc = problem(
            "plan-timeout",
            "Planning time limit",
            503,
            f"planning took longer than {self.opts.plan_timeout:g} s (--plan-timeout); "
            "the plan was dropped",
        ).problem
        reply.send(doc)
        if reply.model is not None:  # that model stays with the late plan: replace it
            self._models.put(RobotModel(self.model_name))

    def _answer(self, query: zenoh.Query, handler: Handler) -> None:
        with query:
            try:
                payload = query.payload.to_bytes() if query.payload is not None else b""
                reply = handler(payload)
                query.reply(
                    query.key_expr,
                    reply.model_dump_json() if isinstance(reply, BaseModel) else json.dumps(reply),
                    encoding=zenoh.Encoding.APPLICATION_JSON,
                )
            except Refusal as exc:
                _reply_err(query, exc.problem)
            except Exception as exc:  # report, never leave the querier waiting
                _reply_err(query, _internal(exc))

    def publish_status(self, status: Status) -> None:
        """Publish a status (re-numbered by this bridge so `seq` counts up per publisher), with
        the driver's count of refused joint states and this session's id as source info."""
        seq = next(self._status_seq)
        status = status.model_copy(
            update={
                "seq": seq,
                "stamp": status.stamp or time.time(),
                "rejected_states": int(getattr(self.driver, "rejected_states", 0)),
            }
        )
        source = zenoh.SourceInfo(self._status_pub.id, seq)
        self._status_pub.put(status.model_dump_json(), source_info=source)

    def _estop_handler(self, on_reset_key: bool):
        """The subscriber callback of `.../estop` or (`on_reset_key`) `.../estop/reset`."""

        def on_sample(sample: zenoh.Sample) -> None:
            self._on_estop(sample, on_reset_key)

        return on_sample

    def _on_estop(self, sample: zenoh.Sample, on_reset_key: bool = False) -> None:
        received = time.time()  # the status below is stamped with the moment of receipt
        intent = estop_intent(
            on_reset_key, sample.payload.to_bytes(), self.opts.estop_reset_key_only
        )
        if intent == "reset":
            self._reset_estop(received)
            return
        if intent == "refused-reset":
            if self.estop.is_set():  # said on status; a reset of nothing latched is ignored
                self._publish_estop_state(received, RESET_KEY_ONLY_REFUSAL)
            return
        self.estop.set()
        self.driver.halt()
        self.publish_status(
            Status(
                stamp=received,
                robot=self.robot_name,
                state="stopped",
                estop=True,
                message="emergency stop latched",
            )
        )

    def _reset_estop(self, received: float) -> None:
        """Clear the latch, unless an execution still runs or the arm still moves (then say why)."""
        why = self._reset_refused()
        if why is None:
            self.estop.clear()
        self._publish_estop_state(received, why)

    def _publish_estop_state(self, received: float, refused: str | None) -> None:
        """The status after a reset: idle when it cleared the latch, else why it did not."""
        self.publish_status(
            Status(
                stamp=received,
                robot=self.robot_name,
                state="idle" if refused is None else "stopped",
                estop=self.estop.is_set(),
                message="emergency stop reset" if refused is None else refused,
            )
        )

    def _reset_hint(self) -> str:
        """How this bridge is told to clear the latch (`springline estop --reset` does it)."""
        key = robot_key(self.robot_name, ESTOP_RESET)
        if self.opts.estop_reset_key_only:
            return f"an operator clears it on {key} (springline estop --reset)"
        return f'publish {{"reset": true}} on estop, or anything on {key} (springline estop)'

    def _reset_refused(self) -> str | None:
        """Why an estop reset is refused now, or None: a running execution, a moving arm."""
        with self._lock:
            run, thread = self._current, self._thread
        if run is not None and thread is not None and thread.is_alive():
            return f"emergency stop reset refused: execution {run.execution} is still running"
        state = self.driver.state()
        speed = 0.0 if state is None else float(np.max(np.abs(state.velocity), initial=0.0))
        if speed > MOVING_SPEED:
            return (
                f"emergency stop reset refused: the arm is still moving ({speed:.3f} rad/s, "
                f"above {MOVING_SPEED:g})"
            )
        return None

    # -- handlers ---------------------------------------------------------------------------

    def _request(self, payload: bytes) -> ExecuteRequest:
        try:
            return ExecuteRequest.model_validate_json(payload or b"{}")
        except ValidationError as exc:
            raise Refusal(validation_problem(exc)) from exc

    def _plan(self, payload: bytes, model: RobotModel, claim: Callable[[], bool]) -> Plan:
        request = self._request(payload)
        return self._make_plan(request, False, model).plan

    def _execute(self, payload: bytes, model: RobotModel, claim: Callable[[], bool]) -> Plan:
        request = self._request(payload)
        if request.dry_run:
            return self._make_plan(request, False, model).plan
        with self._lock:
            self._check_can_move(request)
        planned = self._make_plan(request, True, model)  # outside the lock: cancel never waits
        with self._lock:
            self._check_can_move(request)  # again: something may have started meanwhile
            if not claim():  # the plan came too late and was refused: never start it
                raise problem("plan-timeout", "Planning time limit", 503, "plan dropped")
            run = Execution(
                self._stream_model,
                self.driver,
                planned,
                self.publish_status,
                self.estop,
                self.opts.stream,
                self._command_seq,
            )
            self._current = run
            self._announce(planned)
            self._thread = threading.Thread(target=run.run, name="bridge-stream", daemon=True)
            self.publish_status(
                Status(robot=self.robot_name, execution=run.execution, state="planned")
            )
            self._thread.start()
        return planned.plan

    def _announce(self, planned: PlannedExecution) -> None:
        """Publish the plan and tool path of an execution about to start on `.../plans`."""
        body = planned.plan.model_dump_json()
        reproduction = json.dumps(planned.targets.tolist())
        self._plans_pub.put(f'{{"plan": {body}, "reproduction": {reproduction}}}')

    def _check_can_move(self, request: ExecuteRequest) -> None:
        """Refuse motion now (call under `_lock`): busy, estop, no robot, a wrong stream rate."""
        if self._thread is not None and self._thread.is_alive():
            raise problem(
                "busy",
                "Robot busy",
                409,
                f"execution {self._current.execution if self._current else '?'} is running "
                f"on {self.robot_name}; one execution at a time",
            )
        if self.estop.is_set():
            raise problem("estop", "Emergency stop latched", 409, self._reset_hint())
        if not self.driver.alive():
            raise problem(
                "no-robot",
                "No robot",
                503,
                f"no {self.robot_name} robot is alive: no liveliness token "
                f"{alive_key('robot', self.robot_name)} reaches this bridge",
            )
        rate = getattr(self.driver, "required_rate_hz", None)
        if rate is not None and request.rate_hz != rate:
            raise problem(
                "invalid-input",
                "Invalid input",
                422,
                f"this driver streams at exactly {rate:g} Hz, not {request.rate_hz:g}",
                ["rate_hz"],
            )

    def _cancel(self, payload: bytes) -> dict[str, Any]:
        try:
            req = CancelRequest.model_validate_json(payload or b"{}")
        except ValidationError as exc:
            raise Refusal(validation_problem(exc)) from exc
        with self._lock:
            run, thread = self._current, self._thread
        if run is None or thread is None or not thread.is_alive():
            return {"cancelled": False, "execution": None, "message": "nothing is running"}
        if req.execution is not None and req.execution != run.execution:
            raise problem(
                "not-found",
                "Unknown execution",
                404,
                f"{req.execution} is not running",
                ["execution"],
            )
        run.cancel()
        return {"cancelled": True, "execution": run.execution}

    def _make_plan(
        self, request: ExecuteRequest, moving: bool, model: RobotModel
    ) -> PlannedExecution:
        state = self.driver.state()
        if state is not None:
            q0 = state.position
        elif moving:
            raise problem("no-robot", "No robot", 503, "no joint state from the robot yet")
        elif request.initial_position is not None:
            q0 = np.array(request.initial_position)
            if len(q0) != self.model.nq:
                raise problem(
                    "invalid-input",
                    "Invalid input",
                    422,
                    f"needs {self.model.nq} joint values",
                    ["initial_position"],
                )
        else:
            q0 = self.model.rest
        points = self._points(request)
        execution = f"e-{self._prefix}-{next(self._ids)}"
        try:
            planned = plan_execution(model, request, points, q0, execution)
            bound = self.opts.stream.following_bounds(self.model.nq).tolist()
            plan = planned.plan.model_copy(
                update={"seq": next(self._plan_seq), "following_error": bound}
            )
            return PlannedExecution(plan, planned.trajectory, planned.targets)
        except PlanningError as exc:
            loc = ["reproduction", exc.node] if exc.node is not None else None
            raise problem(exc.kind, PLANNING_TITLES[exc.kind], 422, exc.detail, loc) from exc

    def _points(self, request: ExecuteRequest) -> np.ndarray:
        """The tool path, inline or stored; more than `max_nodes` nodes is refused (413)."""
        if isinstance(request.reproduction, list):
            points = np.array(request.reproduction, dtype=float)
        else:
            points = self._stored(request.reproduction)
        if len(points) > self.opts.max_nodes:
            raise problem(
                "too-large",
                PLANNING_TITLES["too-large"],
                413,
                f"the path has {len(points)} nodes, more than this bridge plans "
                f"({self.opts.max_nodes}, --max-nodes)",
                ["reproduction"],
            )
        return points

    def _stored(self, ref: StoredReproductionRef) -> np.ndarray:
        """Fetch a stored reproduction from the service (its nodes must be 3-D): the service's
        own refusal (404: no such skill or reproduction) passes on; no answer at all is a 503
        naming the key (no service reachable), not a 404."""
        key = _skill_key(ref.skill, ref.reproduction_id)
        refusal: ProblemDocument | None = None
        for reply in self.session.get(key, timeout=self.opts.store_timeout):
            if reply.ok is None:
                refusal = refusal or _service_refusal(reply.err.payload.to_bytes())
                continue
            body = json.loads(reply.ok.payload.to_bytes())
            # a Reproduction, or the service's StoredReproduction (the path under `result`)
            while isinstance(body, dict) and ("reproduction" in body or "result" in body):
                body = body["reproduction"] if "reproduction" in body else body["result"]
            pts = np.array(body, dtype=float)
            if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
                raise problem(
                    "invalid-input",
                    "Invalid input",
                    422,
                    f"stored reproduction is not an n x 3 tool path (shape {pts.shape})",
                    ["reproduction"],
                )
            return pts
        if refusal is not None:
            raise Refusal(refusal)
        raise problem(
            "no-service",
            "No service",
            503,
            f"no service answered for {key} within {self.opts.store_timeout:g} s: none is "
            "reachable from this bridge (check that the service and the bridge connect to "
            "each other or to one router)",
            ["reproduction"],
        )

    # -- lifecycle --------------------------------------------------------------------------

    def wait(self) -> None:
        """Block until the running execution (if any) ends."""
        thread = self._thread
        if thread is not None:
            thread.join()

    def close(self) -> None:
        """Stop any motion, then undeclare everything (the session stays the caller's)."""
        with self._lock:
            run, thread = self._current, self._thread
        if run is not None and thread is not None and thread.is_alive():
            run.cancel()
            thread.join(timeout=5.0)
        self._control.shutdown(wait=False, cancel_futures=True)
        pubs = (self._status_pub, self._plans_pub)
        for entity in (*self._queryables, *self._estop_subs, *pubs, self._token):
            with contextlib.suppress(Exception):
                entity.undeclare()
        self.driver.close()


class _Reply:
    """One planning query, answered once: by its planning thread or by the timeout timer."""

    def __init__(self, query: zenoh.Query) -> None:
        self.query = query
        self.model: RobotModel | None = None
        self._lock = threading.Lock()
        self._owner: int | None = None  # the thread that claimed the answer

    def take_model(self, model: RobotModel) -> bool:
        """Record the model this query plans with; False when it was already answered."""
        with self._lock:
            if self._owner is not None:
                return False
            self.model = model
            return True

    def claim(self) -> bool:
        """True for the first thread that asks (and again for that thread): it alone answers."""
        me = threading.get_ident()
        with self._lock:
            if self._owner is None:
                self._owner = me
            return self._owner == me

    def send(self, outcome: BaseModel | ProblemDocument) -> None:
        """Reply with a model, or reply_err with a problem document, then close the query."""
        with self.query:
            if isinstance(outcome, ProblemDocument):
                _reply_err(self.query, outcome)
            else:
                self.query.reply(
                    self.query.key_expr,
                    outcome.model_dump_json(),
                    encoding=zenoh.Encoding.APPLICATION_JSON,
                )


def _service_refusal(body: bytes) -> ProblemDocument | None:
    """The service's problem document in an error reply (None: a timeout or not a problem)."""
    try:
        return ProblemDocument.model_validate_json(body)
    except ValidationError:
        return None


def _reply_err(query: zenoh.Query, doc: ProblemDocument) -> None:
    query.reply_err(doc.model_dump_json(exclude_none=True), encoding=PROBLEM_JSON)


def _internal(exc: Exception) -> ProblemDocument:
    return ProblemDocument(
        type=TYPE_BASE + "internal", title="Internal error", status=500, detail=repr(exc)
    )
