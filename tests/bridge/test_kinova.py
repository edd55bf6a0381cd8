"""The Kinova driver through a stand-in SDK library compiled from C at test time.

The stand-in (`kinova_stub.c`) exports Kinova's functions with Kinova's struct layouts,
integrates ANGULAR_VELOCITY points like the arm's 10 ms DSP loop, and logs what it receives,
so the ctypes ABI path is exercised for real.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from bridge_support import (
    assert_states_within_limits,
    endpoint,
    free_port,
    springline,
    wait_for,
)

from springline.bridge.drivers import kinova_sdk as sdk
from springline.bridge.drivers.base import DriverError
from springline.bridge.drivers.kinova import (
    KinovaDriver,
    sdk_to_radians,
    sdk_velocity_to_radians,
)
from springline.bridge.model import RobotModel
from springline.schemas.robot import JointCommand

MODEL = RobotModel("jaco2")
PERIOD = 0.01


@pytest.fixture(scope="session")
def stub_library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Compile the stand-in SDK into a temporary directory."""
    gcc = shutil.which("gcc") or shutil.which("cc")
    assert gcc, "a C compiler (gcc) is needed to build the Kinova stand-in"
    out = tmp_path_factory.mktemp("kinova") / "libkinova_stub.so"
    src = Path(__file__).with_name("kinova_stub.c")
    subprocess.run(
        [gcc, "-shared", "-fPIC", "-O2", "-Wall", "-o", str(out), str(src), "-lpthread", "-lm"],
        check=True,
    )
    return out


def read_log(path: Path) -> list[list[str]]:
    return [line.split() for line in path.read_text().splitlines() if line]


@pytest.fixture
def stub_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh stand-in log, the rest posture, and no stand-in or serial settings inherited."""
    log = tmp_path / "sdk.log"
    for name in (
        "SPRINGLINE_KINOVA_SERIAL",
        "SPRINGLINE_KINOVA_STUB_SERIALS",
        "SPRINGLINE_KINOVA_STUB_ROBOT_TYPE",
        "SPRINGLINE_KINOVA_STUB_INIT_ERROR",
    ):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("SPRINGLINE_KINOVA_STUB_LOG", str(log))
    monkeypatch.setenv("SPRINGLINE_KINOVA_STUB_INIT", ",".join(map(str, np.degrees(MODEL.rest))))
    return log


def velocity_command(v: np.ndarray, seq: int) -> JointCommand:
    """A joint velocity command at the rest posture."""
    return JointCommand(
        seq=seq, name=MODEL.joint_names, position=MODEL.rest.tolist(), velocity=v.tolist()
    )


def test_struct_layouts_match_kinova() -> None:
    assert ctypes.sizeof(sdk.AngularPosition) == 40
    assert ctypes.sizeof(sdk.UserPosition) == 76
    assert ctypes.sizeof(sdk.Limitation) == 36
    assert ctypes.sizeof(sdk.TrajectoryPoint) == 120
    assert ctypes.sizeof(sdk.TrajectoryFIFO) == 12
    assert ctypes.sizeof(sdk.KinovaDevice) == 60
    assert sdk.UserPosition.CartesianPosition.offset == 8
    assert sdk.UserPosition.Actuators.offset == 32
    assert sdk.UserPosition.HandMode.offset == 60
    assert sdk.UserPosition.Fingers.offset == 64
    assert sdk.TrajectoryPoint.LimitationsActive.offset == 76
    assert sdk.TrajectoryPoint.SynchroType.offset == 80
    assert sdk.TrajectoryPoint.Limitations.offset == 84
    assert ctypes.sizeof(sdk.QuickStatus) == 14
    assert sdk.QuickStatus.RetractType.offset == 3
    assert sdk.QuickStatus.RobotType.offset == 11
    assert sdk.QuickStatus.TorqueSensorsStatus.offset == 13
    assert sdk.KinovaDevice.Model.offset == 20
    assert sdk.KinovaDevice.VersionMajor.offset == 40
    assert sdk.KinovaDevice.DeviceID.offset == 56


def test_unit_conversions() -> None:
    # The firmware reports half the 0..360 value: doubled first, then 181..360 are negative.
    np.testing.assert_allclose(
        sdk_velocity_to_radians([5, 175, 0, 90, 90.5, 179.5, 45]),
        np.radians([10, -10, 0, 180, -179, -1, 90]),
    )
    q = sdk_to_radians([180 + 360, 180, -90, 90, 720 + 1, 200, 359])
    np.testing.assert_allclose(q, np.radians([180, 180, 270, 90, 1, 200, 359]))


def test_driver_in_process_sends_velocity_points_in_degrees(stub_library, tmp_path, monkeypatch):
    log = tmp_path / "sdk.log"
    monkeypatch.setenv("SPRINGLINE_KINOVA_STUB_LOG", str(log))
    monkeypatch.setenv("SPRINGLINE_KINOVA_STUB_INIT", ",".join(map(str, np.degrees(MODEL.rest))))
    got = []
    drv = KinovaDriver("jaco2", MODEL.joint_names, str(stub_library), got.append, 100.0)
    try:
        assert drv.alive() and drv.device == "STUB00000001"
        np.testing.assert_allclose(drv.state().position, MODEL.rest, atol=1e-5)
        v = np.array([0.1, -0.1, 0, 0, 0, 0, 0.2])
        for k in range(20):
            drv.send(
                JointCommand(
                    seq=k + 1,
                    name=MODEL.joint_names,
                    position=MODEL.rest.tolist(),
                    velocity=v.tolist(),
                )
            )
            time.sleep(PERIOD)
        drv.halt()
        time.sleep(0.05)
        moved = drv.state().position - MODEL.rest
        assert np.all(np.sign(moved[[0, 1, 6]]) == [1, -1, 1]) and np.all(np.abs(moved[2:6]) < 1e-6)
        assert got and got[-1].name == MODEL.joint_names
    finally:
        drv.close()
    rows = read_log(log)
    points = [r for r in rows if r[0] == "P"]
    assert len(points) == 22  # 20 commands, halt(), and close()'s halt
    assert all(r[2] == str(sdk.ANGULAR_VELOCITY) for r in points)
    np.testing.assert_allclose([float(x) for x in points[0][3:10]], np.degrees(v), rtol=1e-6)
    assert [r[0] for r in rows].count("E") >= 2 and rows[-1][0] == "C"


def test_box_opening_through_the_kinova_driver(start_stack, stub_library, tmp_path, box_opening):
    path, q0 = box_opening
    log = tmp_path / "sdk.log"
    env = {
        "SPRINGLINE_KINOVA_STUB_LOG": str(log),
        "SPRINGLINE_KINOVA_STUB_INIT": ",".join(f"{v:.9f}" for v in np.degrees(q0)),
    }
    stack = start_stack(
        driver="kinova", mock=False, env=env, bridge_args=("--kinova-lib", str(stub_library))
    )
    _, err = stack.query("execute", {"reproduction": path.tolist(), "rate_hz": 50})
    assert err["status"] == 422 and err["errors"][0]["loc"] == ["rate_hz"]
    since = time.monotonic()
    plan, err = stack.query(
        "execute", {"reproduction": path.tolist(), "orientation": "free", "speed_scale": 1.0}
    )
    assert err is None, err
    final = stack.wait_done(plan["execution"], timeout=plan["duration"] + 60)
    assert final["state"] == "done", final.get("message", final)
    time.sleep(0.1)
    states = stack.recorder.get("joint_state", since)
    assert_states_within_limits(states)
    tool = MODEL.fk_position(np.array(states[-1]["position"]))
    assert np.linalg.norm(tool - path[-1]) <= 1e-3
    assert final["tracking_error"] < 1e-3

    # What the arm received: ANGULAR_VELOCITY points in degrees/s, within the limits, and no
    # backlog in its FIFO. The stream feeds one point per 10 ms loop, so the queue is one to
    # three deep: which, depends on where the sends fall against the arm's own 10 ms ticks,
    # and that phase moves by a tick when a late send finds the FIFO empty (the arm restarts
    # its ticks from it). It never holds 100 ms worth, and it does not grow: a stream even 1%
    # ahead of the arm would add a point every second.
    points = [r for r in read_log(log) if r[0] == "P"]
    assert len(points) >= final["commands"]
    assert all(r[2] == str(sdk.ANGULAR_VELOCITY) for r in points)
    v = np.radians(np.array([[float(x) for x in r[3:10]] for r in points]))
    assert np.all(np.abs(v) <= MODEL.limits.velocity * (1 + 1e-6))
    depth = [int(r[10]) for r in points]
    quarter = max(1, len(depth) // 4)
    assert np.median(depth) <= 3
    assert max(depth) <= 10
    assert np.median(depth[-quarter:]) <= np.median(depth[:quarter]) + 2

    # Emergency stop through the SDK: zero velocity and trajectories erased, at once.
    back = path[::-1][:25].tolist()
    plan, err = stack.query("execute", {"reproduction": back, "orientation": "free"})
    assert err is None, err
    wait_for(
        lambda: len(
            [
                c
                for c in stack.recorder.get("status")
                if c.get("execution") == plan["execution"]
                and c["state"] == "running"
                and c["progress"] > 0.05
            ]
        ),
        60,
        "motion",
    )
    stack.put("estop", {})
    final = stack.wait_done(plan["execution"], timeout=10)
    assert final["state"] == "stopped" and final["estop"]
    time.sleep(0.2)
    rows = read_log(log)
    assert any(r[0] == "E" for r in rows[-5:])
    after = [s for s in stack.recorder.get("joint_state") if s["stamp"] > final["stamp"] + PERIOD]
    q = np.array([s["position"] for s in after])
    assert len(q) > 3 and np.ptp(q, axis=0).max() < 1e-6


def test_missing_or_foreign_library_is_a_clear_driver_error(tmp_path) -> None:
    with pytest.raises(DriverError, match="not loadable"):
        KinovaDriver("jaco2", MODEL.joint_names, str(tmp_path / "USBCommandLayerUbuntu.so"))
    libm = ctypes.util.find_library("m")
    with pytest.raises(DriverError, match="lacks a Kinova SDK function"):
        KinovaDriver("jaco2", MODEL.joint_names, libm)


def test_start_up_is_kinova_ros_sequence(stub_library, stub_env) -> None:
    drv = KinovaDriver("jaco2", MODEL.joint_names, str(stub_library))
    drv.close()
    rows = read_log(stub_env)
    tags = [r[0] for r in rows]
    # InitAPI, RefresDevicesList, GetDevices, SetActiveDevice, GetQuickStatus, then the kick
    # (startAPI: Start; stopAPI: Stop, Erase; startAPI after a stop: Stop, 50 ms, Start),
    # then angular control and an empty FIFO.
    assert tags[:12] == ["I", "R", "D", "A", "Q", "S", "T", "E", "T", "S", "G", "E"]
    assert rows[3][2] == "STUB00000001" and rows[5][2] == "0" and rows[9][2] == "1"
    assert float(rows[9][1]) - float(rows[8][1]) >= 0.05
    assert tags[-1] == "C" and tags.count("C") == 1


def test_cold_arm_ignores_points_until_the_kick(stub_library, stub_env) -> None:
    lib = sdk.load(str(stub_library))
    pos = sdk.AngularPosition()
    point = sdk.TrajectoryPoint()
    point.Position.Type = sdk.ANGULAR_VELOCITY
    sdk.set_angles(point.Position.Actuators, [20.0] * 7)

    def move() -> float:
        """Stream 10 points at 100 Hz; how far joint 1 went (degrees)."""
        lib.GetAngularPosition(ctypes.byref(pos))
        before = pos.Actuators.Actuator1
        for _ in range(10):
            assert lib.SendAdvanceTrajectory(point) == sdk.NO_ERROR_KINOVA
            time.sleep(PERIOD)
        time.sleep(5 * PERIOD)
        lib.GetAngularPosition(ctypes.byref(pos))
        return pos.Actuators.Actuator1 - before

    assert lib.InitAPI() == sdk.NO_ERROR_KINOVA
    try:
        devices = (sdk.KinovaDevice * sdk.MAX_KINOVA_DEVICE)()
        result = ctypes.c_int(0)
        assert lib.GetDevices(ctypes.byref(devices), ctypes.byref(result)) == 1
        assert lib.SetActiveDevice(devices[0]) == sdk.NO_ERROR_KINOVA
        assert lib.StartControlAPI() == sdk.NO_ERROR_KINOVA
        assert lib.SetAngularControl() == sdk.NO_ERROR_KINOVA
        assert move() == 0.0  # one StartControlAPI is not enough for a cold arm
        lib.StopControlAPI()
        assert move() == 0.0  # nor points without API control
        lib.StartControlAPI()
        assert move() > 1.0  # start, stop, start: it listens
    finally:
        lib.CloseAPI()
    tags = [r[0] for r in read_log(stub_env)]
    assert tags.count("p") == 20 and tags.count("P") == 10


def test_velocity_read_is_doubled_and_signed(stub_library, stub_env) -> None:
    drv = KinovaDriver("jaco2", MODEL.joint_names, str(stub_library))
    v = np.array([0.1, -0.2, 0, 0, 0, 0, 0.3])
    try:
        for k in range(50):  # half a second queued: the arm moves at v meanwhile
            drv.send(velocity_command(v, k + 1))
        time.sleep(0.1)
        raw = sdk.AngularPosition()
        assert drv.lib.GetAngularVelocity(ctypes.byref(raw)) == sdk.NO_ERROR_KINOVA
        expected_raw = np.where(np.degrees(v) < 0, np.degrees(v) + 360, np.degrees(v)) / 2
        np.testing.assert_allclose(sdk.angles(raw.Actuators), expected_raw, atol=1e-4)
        np.testing.assert_allclose(drv.state().velocity, v, atol=1e-5)
    finally:
        drv.close()


def test_second_device_chosen_by_serial(stub_library, stub_env, monkeypatch) -> None:
    monkeypatch.setenv("SPRINGLINE_KINOVA_STUB_SERIALS", "STUB00000001,STUB00000002")
    drv = KinovaDriver("jaco2", MODEL.joint_names, str(stub_library), serial="STUB00000002")
    try:
        assert drv.alive() and drv.device == "STUB00000002"
    finally:
        drv.close()
    active = [r for r in read_log(stub_env) if r[0] == "A"]
    assert [r[2:] for r in active] == [["STUB00000002", "1"]]


@pytest.mark.parametrize(
    ("stub", "serial", "message"),
    [
        ({"SPRINGLINE_KINOVA_STUB_SERIALS": ""}, None, r"no Kinova device found"),
        (
            {"SPRINGLINE_KINOVA_STUB_SERIALS": "STUB00000001,STUB00000002"},
            "STUB00000003",
            r"no Kinova device with serial 'STUB00000003'; found: STUB00000001, STUB00000002",
        ),
        (
            {"SPRINGLINE_KINOVA_STUB_SERIALS": "STUB00000001,STUB00000002"},
            None,
            r"2 Kinova devices found \(STUB00000001, STUB00000002\): choose one with "
            r"--kinova-serial",
        ),
        (
            {"SPRINGLINE_KINOVA_STUB_ROBOT_TYPE": "1"},
            None,
            r"Kinova arm STUB00000001 is a MICO_6DOF_SERVICE \(RobotType 1\), but the bridge "
            r"drives a j2s7s300, SPHERICAL_7DOF_SERVICE \(RobotType 8\)",
        ),
        ({"SPRINGLINE_KINOVA_STUB_INIT_ERROR": "2001"}, None, r"InitAPI returned error 2001"),
    ],
    ids=["no-device", "unknown-serial", "several-no-serial", "wrong-robot-type", "init-fails"],
)
def test_start_up_failures_are_clear_and_close_the_api(
    stub_library, stub_env, monkeypatch, stub: dict[str, str], serial: str | None, message: str
) -> None:
    for name, value in stub.items():
        monkeypatch.setenv(name, value)
    with pytest.raises(DriverError, match=message):
        KinovaDriver("jaco2", MODEL.joint_names, str(stub_library), serial=serial)
    tags = [r[0] for r in read_log(stub_env)]
    assert tags[-1] == "C" and tags.count("C") == 1, tags
    assert "S" not in tags  # API control was never taken


def test_bridge_command_passes_the_kinova_serial(stub_library, stub_env, monkeypatch) -> None:
    monkeypatch.setenv("SPRINGLINE_KINOVA_STUB_SERIALS", "STUB00000001,STUB00000002")
    out = subprocess.run(
        springline(
            "bridge",
            "--driver",
            "kinova",
            "--kinova-lib",
            str(stub_library),
            "--kinova-serial",
            "NOPE",
            "--listen",
            endpoint(free_port()),
        ),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 1
    assert "no Kinova device with serial 'NOPE'; found: STUB00000001, STUB00000002" in out.stderr
