"""Driver for a real Kinova Jaco2 through Kinova's SDK shared library (ctypes).

Start-up follows kinova-ros's KinovaComm constructor: the arm chosen by serial number, its
robot type checked, and the control API kick-started (a cold-booted arm ignores the API until
then); any failure closes the API again. Commands become ANGULAR_VELOCITY trajectory points in
degrees/s sent with SendAdvanceTrajectory, one per period of the stream (which runs at exactly
100 Hz for this arm: the DSP loops every 10 ms, ROBOTICS.md 4.3); `halt()` sends a zero point
and erases the arm's trajectory buffer. A poll thread reads the joint angles at a fixed rate,
converts them to radians (continuous joints normalised to [0, 2 pi); velocities doubled as
kinova-ros does, then taken from Kinova's 0..360 convention) and hands each state to
`on_state` (the bridge publishes it as `joint_state`). Every SDK call is serialised by one lock.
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
KICK_PAUSE = 0.05
"""kinova-ros's pause (s) between StopControlAPI and StartControlAPI on a restart."""
VELOCITY_SCALE = 2.0
"""kinova-ros doubles GetAngularVelocity: "velocities reported back by firmware seem to be half"."""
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


def sdk_velocity_to_radians(reported: list[float]) -> np.ndarray:
    """GetAngularVelocity's values to rad/s, in kinova-ros's order.

    kinova-ros first doubles what the firmware reports (kinova_comm.cpp, getJointVelocities),
    then maps the 0..360 convention, 0..180 positive and 181..360 negative, to signed degrees/s
    (kinova_arm.cpp, convertKinDeg), then converts to radians.
    """
    v = VELOCITY_SCALE * np.array(reported, dtype=float)
    v = np.where(v > 180.0, v - 360.0, v)
    return np.radians(v)


def device_serial(device: sdk.KinovaDevice) -> str:
    """A KinovaDevice's SerialNumber as text."""
    return device.SerialNumber.decode(errors="replace").strip()


def choose_device(devices: list[sdk.KinovaDevice], serial: str | None) -> sdk.KinovaDevice:
    """The device to drive: the one whose SerialNumber is `serial`, else the only one.

    A serial must match exactly (kinova-ros compares only a common prefix, so "PJ00" or an
    empty serial on the arm would match): with two arms on one computer, moving the wrong one
    is the failure to rule out. Without a serial the only device is used, and several devices
    are refused with their serials listed rather than taking whichever the USB layer lists
    first (kinova-ros's choice).
    """
    serials = [device_serial(d) for d in devices]
    listed = ", ".join(serials)
    if not devices:
        raise DriverError("no Kinova device found (is the arm plugged in over USB and powered?)")
    if serial:
        if serial.strip() in serials:
            return devices[serials.index(serial.strip())]
        raise DriverError(f"no Kinova device with serial {serial!r}; found: {listed}")
    if len(devices) > 1:
        raise DriverError(
            f"{len(devices)} Kinova devices found ({listed}): choose one with --kinova-serial"
        )
    return devices[0]


class KinovaDriver:
    """A Jaco2 through the SDK library found at `library` (a path or a name for the loader).

    `serial` (or SPRINGLINE_KINOVA_SERIAL) chooses the arm by KinovaDevice.SerialNumber; see
    `choose_device`. Start-up follows kinova-ros's KinovaComm constructor (`_start`).
    """

    required_rate_hz = 100.0
    """The arm's DSP loops every 10 ms: velocity points must arrive at exactly 100 Hz."""
    robot_type = sdk.SPHERICAL_7DOF_SERVICE
    """The QuickStatus.RobotType of the arm the model describes (j2s7s300)."""
    model_name = "j2s7s300"

    def __init__(
        self,
        robot: str,
        joint_names: list[str],
        library: str | None = None,
        on_state: Callable[[JointState], None] | None = None,
        state_rate_hz: float = 100.0,
        serial: str | None = None,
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
        self._control = False
        self._state: StateSample | None = None
        self._seq = 0
        self._on_state = on_state
        self.points_sent = 0
        self._period = 1.0 / state_rate_hz
        self._start(serial if serial is not None else os.environ.get("SPRINGLINE_KINOVA_SERIAL"))
        self._stop = threading.Event()
        self._poller = threading.Thread(target=self._poll, name="kinova-state", daemon=True)
        self._poller.start()

    def _start(self, serial: str | None) -> None:
        """InitAPI, choose and check the arm, take API control; CloseAPI on any failure.

        The order is kinova-ros's: InitAPI, RefresDevicesList, GetDevices, SetActiveDevice,
        GetQuickStatus (robot type), then the control API kick-start. A failure anywhere
        releases API control if it was taken and calls CloseAPI, InitAPI's own failure
        included (kinova-ros throws from its constructor there and never closes), so whatever
        InitAPI managed to open is released; then a DriverError says what failed.
        """
        self._control = False
        code = self.lib.InitAPI()
        if code != sdk.NO_ERROR_KINOVA:
            self.lib.CloseAPI()
            raise DriverError(f"Kinova InitAPI returned error {code}")
        try:
            device = self._active_device(serial)
            self._check_robot_type(device)
            self._kick_start()
            self._call("SetAngularControl")
            self._call("EraseAllTrajectories")
            self._ok = True
            self._read()
        except DriverError:
            self._ok = False
            if self._control:
                self.lib.StopControlAPI()
            self.lib.CloseAPI()
            raise
        self.device = device

    def _active_device(self, serial: str | None) -> str:
        """RefresDevicesList, GetDevices, `choose_device`, SetActiveDevice: the serial used."""
        self.lib.RefresDevicesList()  # its result is ignored, as kinova-ros does
        devices = (sdk.KinovaDevice * sdk.MAX_KINOVA_DEVICE)()
        result = ctypes.c_int(sdk.NO_ERROR_KINOVA)
        found = self.lib.GetDevices(ctypes.byref(devices), ctypes.byref(result))
        if result.value != sdk.NO_ERROR_KINOVA:
            raise DriverError(f"Kinova GetDevices returned error {result.value}")
        device = choose_device(list(devices[: max(0, min(found, sdk.MAX_KINOVA_DEVICE))]), serial)
        self._call("SetActiveDevice", device)
        return device_serial(device)

    def _check_robot_type(self, device: str) -> None:
        """Refuse an arm whose GetQuickStatus RobotType is not the model's (a j2s7s300)."""
        status = sdk.QuickStatus()
        self._call("GetQuickStatus", ctypes.byref(status))
        if status.RobotType != self.robot_type:
            raise DriverError(
                f"Kinova arm {device} is a {sdk.robot_type_name(status.RobotType)} "
                f"(RobotType {status.RobotType}), but the bridge drives a {self.model_name}, "
                f"{sdk.robot_type_name(self.robot_type)} (RobotType {self.robot_type})"
            )

    def _kick_start(self) -> None:
        """Take API control the way kinova-ros does, so a cold-booted arm listens.

        kinova-ros calls startAPI(); stopAPI(); startAPI(). stopAPI() is StopControlAPI then
        EraseAllTrajectories and marks a software stop, so the second startAPI() first calls
        StopControlAPI again and waits 50 ms before StartControlAPI. The SDK calls are
        therefore Start, Stop, Erase, Stop, (50 ms), Start.
        """
        self._call("StartControlAPI")
        self._control = True
        self._call("StopControlAPI")
        self._control = False
        self._call("EraseAllTrajectories")
        self._call("StopControlAPI")
        time.sleep(KICK_PAUSE)
        self._call("StartControlAPI")
        self._control = True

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
