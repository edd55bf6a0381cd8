"""The mock robot: a process that behaves like a velocity-controlled arm on zenoh.

It integrates the latest joint command's velocity at a fixed rate, within the model's limits:
a command that breaks a limit (velocity beyond the limit, a step out of the joint range,
non-finite, wrong joints) is refused, reported on `.../refusals` and not executed (the arm
stops instead). It stops when commands stop for longer than `command_timeout`, halts at once
on `.../estop` (latched until `{"reset": true}` there or any sample on `.../estop/reset`: see
`estop.py`), publishes `joint_state` at its own fixed rate, and declares the liveliness token
`springline/v1/alive/robot/<robot>`.

It follows only the execution the bridge announced: a `status` in state planned or running
names the execution and, in its zenoh source info, the bridge's session id; a command is
executed only when it belongs to that execution and carries source info from that same
session. Anything else (an idle robot, another execution, another publisher) is refused and
reported. Without access control a determined publisher can still copy both; TLS and an
access-control policy (docs/security.md) are what make the bridge the only possible source.
An estop reset is refused while the announced execution runs or the arm still moves.

Fault injection, for testing the bridge's supervision: `freeze_after` (the arm stops moving
that long after the first command of an execution, for `freeze_for` or the rest of the
execution, and keeps publishing its state: position held, velocity zero), `lag` (motion follows
the commands that much later) and `drop_rate` (a random fraction of commands is ignored;
`seed` makes it reproducible).
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
import zenoh

from springline.schemas.robot import CommandRefusal, JointCommand, JointState, Status

from .estop import RESET_KEY_ONLY_REFUSAL, estop_intent
from .keys import (
    ESTOP,
    ESTOP_RESET,
    JOINT_COMMAND,
    JOINT_STATE,
    REFUSALS,
    STATUS,
    alive_key,
    robot_key,
)
from .model import RobotModel
from .safety import check_command
from .stream import raise_priority, wait_until

EARLY_S = 0.05
"""How long a command waits for the status announcing its execution before it is refused (s):
the status and the first commands travel on different publishers and may arrive in any order."""
EARLY_MAX = 100
"""Most commands held at once; a flood beyond is refused at once."""
MOVING = 1e-3
"""Speed (rad/s, any joint) above which the arm counts as moving: an estop reset is refused."""


def source_zid(sample: zenoh.Sample) -> str | None:
    """The zenoh session id a sample's publisher put in its source info (None without)."""
    info = sample.source_info
    return None if info is None else str(info.source_id.zid)


@dataclass(frozen=True)
class MockOptions:
    """Rate (Hz) of integration and publication, command staleness bound (s), start pose,
    whether the loop asks for real-time scheduling, and the injected faults (see the module)."""

    rate_hz: float = 100.0
    command_timeout: float = 0.05
    initial_position: tuple[float, ...] | None = None
    realtime: bool = True
    freeze_after: float | None = None
    freeze_for: float | None = None
    lag: float = 0.0
    drop_rate: float = 0.0
    seed: int | None = None
    estop_reset_key_only: bool = False

    def __post_init__(self) -> None:
        """Refuse fault parameters that mean nothing (negative times, a rate outside [0, 1])."""
        for name in ("freeze_after", "freeze_for"):
            value = getattr(self, name)
            if value is not None and not value >= 0.0:
                raise ValueError(f"{name} must be >= 0 s, got {value}")
        if not self.lag >= 0.0:
            raise ValueError(f"lag must be >= 0 s, got {self.lag}")
        if not 0.0 <= self.drop_rate <= 1.0:
            raise ValueError(f"drop_rate must be in [0, 1], got {self.drop_rate}")


class MockRobot:
    """The arm's state and its reaction to commands; `run()` is the fixed-rate loop."""

    def __init__(
        self,
        session: zenoh.Session,
        robot_name: str,
        options: MockOptions,
        robot_id: str | None = None,
    ) -> None:
        self.model = RobotModel(robot_name)
        # the model is `robot_name` (jaco2); the keys are `robot_id`'s (default: the model's)
        self.robot = robot_name = robot_id or robot_name
        self.opts = options
        q0 = options.initial_position or tuple(self.model.rest)
        if len(q0) != self.model.nq:
            raise ValueError(f"initial position needs {self.model.nq} values, got {len(q0)}")
        self.q = np.array(q0, dtype=float)
        if not self.model.within_limits(self.q):
            raise ValueError("initial position is outside the joint limits")
        self.v = np.zeros(self.model.nq)
        self._lock = threading.Lock()
        self._command: tuple[JointCommand, float] | None = None
        self._pending: deque[tuple[JointCommand, float]] = deque()  # received, not yet due
        self._last: JointCommand | None = None
        self._rng = np.random.default_rng(options.seed)
        self._execution = ""  # the execution whose first command started the freeze clock
        self._first_command = 0.0
        self.dropped = 0
        self._estop = False
        self._announced: tuple[str, str] | None = None  # (execution, bridge session id)
        self._ended: tuple[str, str] | None = None  # the last announced one, once it ended
        # commands not (yet) announced: (command, source zid, received, why refused)
        self._early: deque[tuple[JointCommand, str | None, float, str]] = deque()
        self._stop = threading.Event()
        self.session = session
        self._state_pub = session.declare_publisher(
            robot_key(robot_name, JOINT_STATE),
            encoding=zenoh.Encoding.APPLICATION_JSON,
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )
        self._refusal_pub = session.declare_publisher(
            robot_key(robot_name, REFUSALS), encoding=zenoh.Encoding.APPLICATION_JSON
        )
        self._subs = [
            session.declare_subscriber(robot_key(robot_name, JOINT_COMMAND), self._on_command),
            session.declare_subscriber(robot_key(robot_name, ESTOP), self._estop_handler(False)),
            session.declare_subscriber(
                robot_key(robot_name, ESTOP_RESET), self._estop_handler(True)
            ),
            session.declare_subscriber(robot_key(robot_name, STATUS), self._on_status),
        ]
        self._token = session.liveliness().declare_token(alive_key("robot", robot_name))
        self._seq = 0
        self._refusal_seq = 0
        self.refusals = 0

    def _on_command(self, sample: zenoh.Sample) -> None:
        try:
            cmd = JointCommand.model_validate_json(sample.payload.to_bytes())
        except Exception as exc:  # refuse, never crash the callback thread
            self._refuse(-1, "", f"invalid joint command: {exc}")
            return
        zid, now = source_zid(sample), time.monotonic()
        foreign = self._foreign(cmd, zid)
        if foreign is None:
            self._accept(cmd, now)
            return
        if not any(cmd.velocity):
            # A zero command moves nothing. The bridge's last one may arrive after its final
            # status (another publisher): it still stops the arm at once, rather than the last
            # velocity being held until the command timeout. Any other is dropped unrefused.
            with self._lock:
                ended = self._ended
            if ended is not None and (cmd.execution, zid) == ended:
                self._accept(cmd, now)
            return
        # Not (yet) announced: the status that announces it may still be on its way. Held, never
        # executed, for EARLY_S; then refused (see `_expire_early`).
        with self._lock:
            self._early.append((cmd, zid, now, foreign))
            flood = self._early.popleft() if len(self._early) > EARLY_MAX else None
        if flood is not None:
            self._refuse(flood[0].seq, flood[0].execution, flood[3])

    def _accept(self, cmd: JointCommand, now: float) -> None:
        """Queue a command of the announced stream (received at monotonic `now`)."""
        with self._lock:
            if self.opts.drop_rate > 0.0 and self._rng.random() < self.opts.drop_rate:
                self.dropped += 1
                return  # injected fault: this command never arrived
            last = self._last
            if last is not None and cmd.execution == last.execution and cmd.seq <= last.seq:
                return  # stale or reordered within one stream
            if cmd.execution != self._execution:
                self._execution, self._first_command = cmd.execution, now
            self._last = cmd
            self._pending.append((cmd, now))

    def _foreign(self, cmd: JointCommand, zid: str | None) -> str | None:
        """Why `cmd` (published by session `zid`) is not the bridge's announced stream, or None."""
        with self._lock:
            announced = self._announced
        if announced is None:
            return f"no execution announced by the bridge (command for {cmd.execution!r})"
        if cmd.execution != announced[0]:
            return f"execution {cmd.execution!r} is not the announced {announced[0]!r}"
        if zid != announced[1]:
            return f"command from {zid or 'an unnamed publisher'}, not the bridge ({announced[1]})"
        return None

    def _on_status(self, sample: zenoh.Sample) -> None:
        """Track the execution the bridge announced (only statuses naming their session count)."""
        zid = source_zid(sample)
        if zid is None:
            return
        try:
            status = Status.model_validate_json(sample.payload.to_bytes())
        except Exception:  # not a status: ignore, never crash the callback thread
            return
        early: list[tuple[JointCommand, float]] = []
        with self._lock:
            if status.state in ("planned", "running") and status.execution:
                self._announced = (status.execution, zid)
                early = [
                    (c, t)
                    for c, z, t, _ in self._early
                    if (c.execution, z) == (status.execution, zid)
                ]
                self._early = deque(
                    e for e in self._early if (e[0].execution, e[1]) != (status.execution, zid)
                )
            elif self._announced is not None and (
                status.state == "idle" or status.execution == self._announced[0]
            ):
                self._ended = self._announced
                self._announced = None  # the execution ended (or the bridge went idle)
        for cmd, received in early:  # they came before their announcement: follow them now
            self._accept(cmd, received)

    def _expire_early(self, now: float) -> None:
        """Refuse the held commands whose announcement did not come within EARLY_S."""
        with self._lock:
            expired = [e for e in self._early if now - e[2] > EARLY_S]
            self._early = deque(e for e in self._early if now - e[2] <= EARLY_S)
        for cmd, _, _, reason in expired:
            self._refuse(cmd.seq, cmd.execution, reason)

    def _estop_handler(self, on_reset_key: bool):
        """The subscriber callback of `.../estop` or (`on_reset_key`) `.../estop/reset`."""

        def on_sample(sample: zenoh.Sample) -> None:
            self._on_estop(sample, on_reset_key)

        return on_sample

    def _on_estop(self, sample: zenoh.Sample, on_reset_key: bool = False) -> None:
        intent = estop_intent(
            on_reset_key, sample.payload.to_bytes(), self.opts.estop_reset_key_only
        )
        if intent == "refused-reset":
            with self._lock:
                latched = self._estop
            if latched:
                running = self._announced[0] if self._announced else ""
                self._refuse(0, running, RESET_KEY_ONLY_REFUSAL)
            return
        reset = intent == "reset"
        if reset:
            why = self._reset_refused()
            if why is not None:
                self._refuse(0, self._announced[0] if self._announced else "", why)
                return
        with self._lock:
            self._estop = not reset
            if not reset:
                self.v = np.zeros(self.model.nq)
                self._command = None
                self._pending.clear()

    def _reset_refused(self) -> str | None:
        """Why an estop reset is refused now (an execution runs, the arm moves), or None."""
        with self._lock:
            announced, speed = self._announced, float(np.max(np.abs(self.v)))
        if announced is not None:
            return f"estop reset refused: execution {announced[0]} is still running"
        if speed > MOVING:
            return f"estop reset refused: the arm is still moving ({speed:.3f} rad/s)"
        return None

    def _refuse(self, seq: int, execution: str, reason: str) -> None:
        self.refusals += 1
        self._refusal_seq += 1
        msg = CommandRefusal(
            stamp=time.time(),
            seq=self._refusal_seq,
            robot=self.robot,
            command_seq=max(seq, 0),
            execution=execution,
            reason=reason,
        )
        self._refusal_pub.put(msg.model_dump_json())

    def _due_command(self, now: float) -> tuple[JointCommand, float] | None:
        """The command in force at monotonic `now` (received `lag` earlier); call under lock."""
        due = now - self.opts.lag
        while self._pending and self._pending[0][1] <= due:
            self._command = self._pending.popleft()
        if self._command is not None and due - self._command[1] > self.opts.command_timeout:
            self._command = None
        return self._command

    def frozen(self, now: float) -> bool:
        """True while the injected freeze holds the arm (monotonic `now`)."""
        if self.opts.freeze_after is None or not self._execution:
            return False
        since = now - self._first_command - self.opts.freeze_after
        return since >= 0.0 and (self.opts.freeze_for is None or since < self.opts.freeze_for)

    def step(self, dt: float, now: float) -> None:
        """Integrate one period of length `dt` with the command valid at monotonic `now`."""
        self._expire_early(now)
        with self._lock:
            command, estop = self._due_command(now), self._estop
            frozen = self.frozen(now)
        if estop or command is None or frozen:
            self.v = np.zeros(self.model.nq)
        else:
            cmd = command[0]
            v = np.array(cmd.velocity, dtype=float)
            reason = (
                f"joint names {cmd.name} differ from the model's"
                if cmd.name != self.model.joint_names
                else check_command(self.q, v, self.model.limits, dt)
            )
            if reason is not None:
                with self._lock:
                    self._command = None
                self._refuse(cmd.seq, cmd.execution, reason)
                self.v = np.zeros(self.model.nq)
            else:
                self.v = v
        self.q = np.clip(self.q + self.v * dt, self.model.limits.lower, self.model.limits.upper)

    def publish(self) -> None:
        """Publish the current joint state."""
        self._seq += 1
        msg = JointState(
            stamp=time.time(),
            seq=self._seq,
            name=self.model.joint_names,
            position=self.q.tolist(),
            velocity=self.v.tolist(),
            effort=[0.0] * self.model.nq,
        )
        self._state_pub.put(msg.model_dump_json())

    def run(self) -> None:
        """Fixed-rate loop until `stop()` (or SIGTERM/SIGINT when run as a process)."""
        period = 1.0 / self.opts.rate_hz
        if self.opts.realtime:  # an arm's controller is real-time; so is its stand-in
            raise_priority()
            sys.setswitchinterval(0.0005)
        t0 = time.monotonic()
        last = t0
        k = 0
        self.publish()
        while not self._stop.is_set():
            k += 1
            now = wait_until(t0 + k * period, 0.0003)
            self.step(min(now - last, 2 * period), now)
            last = now
            self.publish()

    def stop(self) -> None:
        """End `run()`."""
        self._stop.set()

    def close(self) -> None:
        """Undeclare everything (the session stays the caller's)."""
        for entity in (*self._subs, self._state_pub, self._refusal_pub, self._token):
            with contextlib.suppress(Exception):
                entity.undeclare()


def serve(
    session: zenoh.Session, robot: str, options: MockOptions, robot_id: str | None = None
) -> None:
    """Run a mock robot of model `robot`, named `robot_id`, on `session` until SIGTERM or
    SIGINT."""
    mock = MockRobot(session, robot, options, robot_id)
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: mock.stop())
    try:
        mock.run()
    finally:
        mock.close()
