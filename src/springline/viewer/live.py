"""`springline view --live ROBOT`: the arm moving with the robot's joint_state over zenoh, with
the plan's tool path (from the bridge's `plans`) and the tool path executed since it.

Zenoh callbacks only keep the bytes (a deque, an event); one drawing thread wakes on each new
state, so the arm is moved as soon as a state arrives and never blocks the zenoh threads.
The executed path, which grows, is re-sent at most `PATH_RATE` times a second.
"""

from __future__ import annotations

import collections
import contextlib
import json
import threading
import time
from typing import Any

import numpy as np
import viser

from .motion import ArmView
from .replay import status_text

PATH_RATE = 10.0
"""Executed-path updates per second (the arm itself moves at the joint_state rate)."""
PATH_STEP = 1e-3
"""A new executed-path point once the tool moved this far (m) from the last one."""
PATH_MAX = 5000
"""Executed-path points kept (the oldest go first)."""
LAG_WINDOW = 1000
"""How many recent lags (joint_state stamp to drawn) `lags` keeps."""


class LiveView:
    """One robot's key on an open zenoh session drawn on a viser server until `close()`."""

    def __init__(
        self, server: viser.ViserServer, session: Any, robot_key: str, robot: str = "jaco2"
    ) -> None:
        from springline.bridge.keys import JOINT_STATE, PLANS, STATUS
        from springline.bridge.keys import robot_key as key

        self.server = server
        self.arm = ArmView(server, robot)
        self.arm.look_at_arm()
        self.lags: collections.deque[float] = collections.deque(maxlen=LAG_WINDOW)
        self.drawn = 0
        self._states: collections.deque[bytes] = collections.deque(maxlen=1000)
        self._plans: collections.deque[bytes] = collections.deque(maxlen=10)
        self._status: bytes | None = None
        self._wake = threading.Event()
        self._path_version = 0
        self._tip: np.ndarray | None = None
        self._stop = threading.Event()
        self._executed: collections.deque[np.ndarray] = collections.deque(maxlen=PATH_MAX)
        server.gui.add_markdown(f"**Springline live** `{robot_key}`")
        self.status = server.gui.add_markdown("_waiting for joint_state…_")
        self._subs = [
            session.declare_subscriber(key(robot_key, JOINT_STATE), self._queue(self._states)),
            session.declare_subscriber(key(robot_key, PLANS), self._queue(self._plans)),
            session.declare_subscriber(key(robot_key, STATUS), self._on_status),
        ]
        self._thread = threading.Thread(target=self._run, name="springline-live", daemon=True)
        self._thread.start()

    def _queue(self, into: collections.deque[bytes]):
        def on_sample(sample: Any) -> None:
            into.append(sample.payload.to_bytes())
            self._wake.set()

        return on_sample

    def _on_status(self, sample: Any) -> None:
        self._status = sample.payload.to_bytes()
        self._wake.set()

    def _run(self) -> None:
        last_path, shown = 0.0, -1
        while not self._stop.is_set():
            if self._wake.wait(1.0 / PATH_RATE):
                self._wake.clear()
                with contextlib.suppress(Exception):  # a malformed message is skipped
                    self._draw_plans()
                    self._draw_states()
                    if self._status is not None:
                        status, self._status = self._status, None
                        self.status.content = status_text(json.loads(status))
            now = time.monotonic()
            if now - last_path >= 1.0 / PATH_RATE and self._path_version != shown:
                shown, last_path = self._path_version, now
                self.arm.set_executed(self.executed_path())

    def executed_path(self) -> np.ndarray:
        """The tool path since the last plan: a point per millimetre, ending at the tool."""
        points = list(self._executed)
        if self._tip is not None and (not points or np.any(points[-1] != self._tip)):
            points.append(self._tip)
        return np.array(points).reshape(-1, 3)

    def _draw_plans(self) -> None:
        while self._plans:
            body = json.loads(self._plans.popleft())
            self.arm.set_plan(np.array(body["plan"]["joint_path"]), body.get("reproduction"))
            self._executed.clear()
            self._tip = None
            self._path_version += 1

    def _draw_states(self) -> None:
        last: dict | None = None
        while self._states:
            last = json.loads(self._states.popleft())
            tool = self.arm.model.fk_position(np.array(last["position"]))
            if not self._executed or np.linalg.norm(tool - self._executed[-1]) >= PATH_STEP:
                self._executed.append(tool)
            if self._tip is None or np.any(tool != self._tip):  # at rest: nothing to re-send
                self._tip = tool
                self._path_version += 1
        if last is None:
            return
        self.arm.set_q(np.array(last["position"]))
        self.drawn += 1
        if last.get("stamp"):
            self.lags.append(time.time() - float(last["stamp"]))

    def close(self) -> None:
        """Stop drawing and undeclare the subscriptions (the session stays the caller's)."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=5)
        for sub in self._subs:
            with contextlib.suppress(Exception):
                sub.undeclare()
