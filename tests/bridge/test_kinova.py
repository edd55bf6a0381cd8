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
from bridge_support import assert_states_within_limits, wait_for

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


def test_unit_conversions() -> None:
    np.testing.assert_allclose(
        sdk_velocity_to_radians([10, 350, 0, 180, 181, 359, 90]),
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
