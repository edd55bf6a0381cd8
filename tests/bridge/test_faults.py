"""Faults: a hung robot trips the watchdog, a killed robot makes the bridge stop and fault,
and motion is refused while no robot is alive."""

from __future__ import annotations

import signal
import time

import numpy as np
from bridge_support import wait_for, wait_moving

from springline.bridge.model import RobotModel

MODEL = RobotModel("jaco2")


def long_path() -> list[list[float]]:
    """A slow sweep from the rest posture (the mock robot's default start)."""
    p = MODEL.fk_position(MODEL.rest)
    s = np.linspace(0, 1, 30)
    return (p + np.outer(s, [0.0, 0.15, -0.1])).tolist()


def test_hung_robot_trips_the_watchdog_then_a_killed_robot_faults(start_stack) -> None:
    stack = start_stack()
    mock = stack.processes["mock"]
    body = {"reproduction": long_path(), "orientation": "hold", "speed_scale": 0.3}

    # 1. the robot freezes (SIGSTOP): states stop, the liveliness token stays -> watchdog
    plan, err = stack.query("execute", body)
    assert err is None, err
    wait_moving(stack, time.monotonic())
    mock.send_signal(signal.SIGSTOP)
    try:
        final = stack.wait_done(plan["execution"], timeout=30)
    finally:
        mock.send_signal(signal.SIGCONT)
    assert final["state"] == "fault" and final["message"].startswith("watchdog"), final
    last = [c for c in stack.recorder.get("joint_command") if c["execution"] == plan["execution"]]
    assert np.max(np.abs(last[-1]["velocity"])) == 0.0

    # the robot recovers; a new execution runs
    since = time.monotonic()
    wait_for(lambda: len(stack.recorder.get("joint_state", since)) > 10, 30, "states again")

    # 2. the robot is killed mid-run: the bridge stops and reports a fault
    plan, err = stack.query("execute", body)
    assert err is None, err

    wait_moving(stack, since)
    mock.kill()
    mock.wait(timeout=10)
    final = stack.wait_done(plan["execution"], timeout=30)
    assert final["state"] == "fault", final
    assert "liveliness" in final["message"] or "watchdog" in final["message"]

    # 3. with no robot alive, motion is refused (planning still works from a given pose)
    wait_for(lambda: "springline/v1/alive/robot/jaco2" not in stack.alive(), 10, "token gone")
    _, err = stack.query("execute", body)
    assert err["status"] == 503 and err["type"].endswith("no-robot")
    plan, err = stack.query("plan", {**body, "initial_position": MODEL.rest.tolist()})
    assert err is None and plan["start_position"] == MODEL.rest.tolist()


def test_bridge_without_robot_refuses_motion(start_stack) -> None:
    stack = start_stack(mock=False)
    _, err = stack.query("execute", {"reproduction": long_path()})
    assert err["status"] == 503 and "no jaco2 robot is alive" in err["detail"]
    reply, err = stack.query("cancel", {})
    assert err is None and reply["cancelled"] is False
