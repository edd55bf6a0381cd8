"""Driver for the mock robot (or any arm behind a zenoh joint_command/joint_state pair).

Commands go out on `springline/v1/robots/<robot>/joint_command` (express, real-time
priority); states come in on `.../joint_state`; the robot is alive while its liveliness token
`springline/v1/alive/robot/<robot>` exists. Commands carry the publisher's entity id as
zenoh source info, so the mock robot can tell the bridge's stream from another publisher's.
States pass `StateGate` (no future stamps, no impossible seq jumps) before they count.
"""

from __future__ import annotations

import contextlib
import threading
import time

import numpy as np
import zenoh

from springline.schemas.robot import JointCommand, JointState

from ..keys import JOINT_COMMAND, JOINT_STATE, alive_key, robot_key
from ..plausibility import StateGate
from .base import StateSample


class ZenohDriver:
    """Talks to a robot process over an open zenoh session (the session stays the caller's)."""

    def __init__(self, session: zenoh.Session, robot: str, joint_names: list[str]) -> None:
        self.robot = robot
        self.joint_names = joint_names
        self._lock = threading.Lock()
        self._state: StateSample | None = None
        self._alive: set[str] = set()
        self._pub = session.declare_publisher(
            robot_key(robot, JOINT_COMMAND),
            encoding=zenoh.Encoding.APPLICATION_JSON,
            priority=zenoh.Priority.REAL_TIME,
            congestion_control=zenoh.CongestionControl.DROP,
            express=True,
        )
        self._sub = session.declare_subscriber(robot_key(robot, JOINT_STATE), self._on_state)
        self._live = session.liveliness().declare_subscriber(
            alive_key("robot", robot), self._on_alive, history=True
        )
        self._malformed = 0
        self._gate = StateGate()

    @property
    def rejected_states(self) -> int:
        """States refused so far: malformed, or refused by the plausibility gate."""
        return self._malformed + self._gate.rejected

    def _on_state(self, sample: zenoh.Sample) -> None:
        try:
            msg = JointState.model_validate_json(sample.payload.to_bytes())
            if msg.name != self.joint_names:
                raise ValueError(f"joint names {msg.name} differ from the model's")
            vel = msg.velocity or [0.0] * len(msg.position)
            s = StateSample(
                np.array(msg.position), np.array(vel), msg.stamp, time.monotonic(), msg.seq
            )
        except Exception:  # a bad state must never kill the zenoh callback thread
            self._malformed += 1
            return
        with self._lock:
            if self._gate.admit(s, time.time()):
                self._state = s

    def _on_alive(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(key)
            else:
                self._alive.discard(key)
                self._state = None  # a robot that went away has no current state
                self._gate.reset()  # and one that comes back starts a new state stream

    def alive(self) -> bool:
        """True while the robot's liveliness token exists."""
        with self._lock:
            return bool(self._alive)

    def state(self) -> StateSample | None:
        """Latest joint state received (None before the first or after the robot left)."""
        with self._lock:
            return self._state

    def send(self, command: JointCommand) -> None:
        """Publish one command, with this publisher's id as source info (see the module)."""
        source = zenoh.SourceInfo(self._pub.id, command.seq)
        self._pub.put(command.model_dump_json(), source_info=source)

    def halt(self) -> None:
        """Nothing is buffered on the mock robot; its own e-stop subscription stops it."""

    def close(self) -> None:
        """Undeclare the publisher and subscribers."""
        for entity in (self._pub, self._sub, self._live):
            with contextlib.suppress(Exception):  # already closed with the session
                entity.undeclare()
