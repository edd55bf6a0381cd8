"""Driver for a real Kinova Jaco2 through Kinova's SDK shared library (ctypes).

Commands become ANGULAR_VELOCITY trajectory points in degrees/s sent with
SendAdvanceTrajectory, one per period of the stream (which runs at exactly 100 Hz for this
arm: the DSP loops every 10 ms, ROBOTICS.md 4.3); `halt()` sends a zero point and erases the
arm's trajectory buffer. A poll thread reads the joint angles at a fixed rate, converts them to
radians (continuous joints normalised to [0, 2 pi), velocities from Kinova's 0..360 convention)
and hands each state to `on_state` (the bridge publishes it as `joint_state`). Every SDK call is
serialised by one lock.
"""

from __future__ import annotations

import ctypes
import math
import os
import threading
import time
from collections.abc import Callable

import numpy as np
import zenoh

from springline.schemas.robot import JointCommand, JointState

from ..keys import JOINT_STATE, robot_key
from . import kinova_sdk as sdk
from .base import DriverError, StateSample

DEFAULT_LIBRARY = "USBCommandLayerUbuntu.so"
CONTINUOUS = (0, 2, 4, 6)
"""Joints 1, 3, 5, 7: continuous on the arm; their angles are wrapped into [0, 2 pi)."""


def sdk_to_radians(degrees: list[float]) -> np.ndarray:
    """Kinova angles (degrees, maybe unwrapped) to model radians."""
    q = np.radians(np.array(degrees, dtype=float))
    for j in CONTINUOUS:
        q[j] = math.fmod(q[j], 2 * math.pi)
        if q[j] < 0:
            q[j] += 2 * math.pi
    return q


def sdk_velocity_to_radians(degrees_per_s: list[float]) -> np.ndarray:
    """Kinova angular velocities (0..180 positive, 181..360 negative) to rad/s."""
    v = np.array(degrees_per_s, dtype=float)
    v = np.where(v > 180.0, v - 360.0, v)
    return np.radians(v)


class KinovaDriver:
    """A Jaco2 through the SDK library found at `library` (a path or a name for the loader)."""

    required_rate_hz = 100.0
    """The arm's DSP loops every 10 ms: velocity points must arrive at exactly 100 Hz."""

    def __init__(
        self,
        robot: str,
        joint_names: list[str],
        library: str | None = None,
        on_state: Callable[[JointState], None] | None = None,
        state_rate_hz: float = 100.0,
    ) -> None:
        self.robot = robot
        self.joint_names = joint_names
        path = library or os.environ.get("SPRINGLINE_KINOVA_LIB") or DEFAULT_LIBRARY
        try:
            self.lib = sdk.load(path)
        except OSError as exc:
            raise DriverError(f"Kinova SDK library {path!r} not loadable: {exc}") from exc
        except AttributeError as exc:
            raise DriverError(f"{path!r} lacks a Kinova SDK function: {exc}") from exc
        self._lock = threading.Lock()
        self._ok = False
        self._state: StateSample | None = None
        self._seq = 0
        self._on_state = on_state
        self.points_sent = 0
        self._call("InitAPI")
        devices = (sdk.KinovaDevice * sdk.MAX_KINOVA_DEVICE)()
        count = ctypes.c_int(0)  # GetDevices' result code
        found = self.lib.GetDevices(ctypes.byref(devices), ctypes.byref(count))
        if found < 1 or count.value != sdk.NO_ERROR_KINOVA:
            self.lib.CloseAPI()
            raise DriverError("no Kinova device found (GetDevices returned 0)")
        self.device = devices[0].SerialNumber.decode(errors="replace")
        self._call("SetActiveDevice", devices[0])
        self._call("StartControlAPI")
        self._call("SetAngularControl")
        self._call("EraseAllTrajectories")
        self._ok = True
        self._period = 1.0 / state_rate_hz
        self._stop = threading.Event()
        self._read()
        self._poller = threading.Thread(target=self._poll, name="kinova-state", daemon=True)
        self._poller.start()

    def _call(self, name: str, *args) -> None:
        code = getattr(self.lib, name)(*args)
        if code != sdk.NO_ERROR_KINOVA:
            self._ok = False
            raise DriverError(f"Kinova {name} returned error {code}")

    def _read(self) -> StateSample:
        pos, vel = sdk.AngularPosition(), sdk.AngularPosition()
        with self._lock:
            self._call("GetAngularPosition", ctypes.byref(pos))
            self._call("GetAngularVelocity", ctypes.byref(vel))
        self._seq += 1
        q = sdk_to_radians(sdk.angles(pos.Actuators))
        if self._state is not None:  # keep continuous joints on the branch they are on
            last = self._state.position
            for j in CONTINUOUS:
                q[j] = last[j] + math.remainder(q[j] - last[j], 2 * math.pi)
        sample = StateSample(
            q,
            sdk_velocity_to_radians(sdk.angles(vel.Actuators)),
            time.time(),
            time.monotonic(),
            self._seq,
        )
        self._state = sample
        if self._on_state is not None:
            self._on_state(
                JointState(
                    stamp=sample.stamp,
                    seq=sample.seq,
                    name=self.joint_names,
                    position=sample.position.tolist(),
                    velocity=sample.velocity.tolist(),
                    effort=[0.0] * len(self.joint_names),
                )
            )
        return sample

    def _poll(self) -> None:
        t0 = time.monotonic()
        k = 0
        while not self._stop.is_set():
            k += 1
            delay = t0 + k * self._period - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            try:
                self._read()
            except DriverError:
                self._state = None
                return

    def alive(self) -> bool:
        """True while the SDK answers without error."""
        return self._ok

    def state(self) -> StateSample | None:
        """The joint state the poll thread read last."""
        return self._state

    def send(self, command: JointCommand) -> None:
        """One ANGULAR_VELOCITY point (degrees/s) through SendAdvanceTrajectory."""
        point = sdk.TrajectoryPoint()
        point.Position.Type = sdk.ANGULAR_VELOCITY
        point.Position.HandMode = sdk.HAND_NOMOVEMENT
        sdk.set_angles(point.Position.Actuators, np.degrees(command.velocity).tolist())
        point.LimitationsActive = 0
        with self._lock:
            self._call("SendAdvanceTrajectory", point)
        self.points_sent += 1

    def halt(self) -> None:
        """Zero velocity and erase the arm's trajectory buffer."""
        if not self._ok:
            return
        point = sdk.TrajectoryPoint()
        point.Position.Type = sdk.ANGULAR_VELOCITY
        with self._lock:
            self.lib.EraseAllTrajectories()
            self.lib.SendAdvanceTrajectory(point)

    def close(self) -> None:
        """Stop polling, release API control, close the SDK (idempotent)."""
        if getattr(self, "_stop", None) is None:
            return
        self._stop.set()
        if self._poller.is_alive():
            self._poller.join(timeout=1.0)
        if self._ok:
            self.halt()
            with self._lock:
                self.lib.StopControlAPI()
                self.lib.CloseAPI()
        self._ok = False


def zenoh_state_publisher(session: zenoh.Session, robot: str) -> Callable[[JointState], None]:
    """A callback that publishes each joint state on `springline/v1/robots/<robot>/joint_state`."""
    pub = session.declare_publisher(
        robot_key(robot, JOINT_STATE),
        encoding=zenoh.Encoding.APPLICATION_JSON,
        priority=zenoh.Priority.REAL_TIME,
        express=True,
    )

    def publish(state: JointState) -> None:
        pub.put(state.model_dump_json())

    return publish
