"""Helpers of the reliability tests: short paths from where the arm is, motion checks."""

from __future__ import annotations

import time

import numpy as np

from springline.bridge.model import RobotModel

MODEL = RobotModel("jaco2")


def arm_q(stack, timeout: float = 5.0) -> np.ndarray:
    """The arm's configuration once at rest: its last 10 joint states (0.1 s) still and equal.

    A previous motion's final status may arrive before its last joint states: the latest state
    alone can be a pose the arm is still leaving (by ~1e-5 rad after a settle)."""
    deadline = time.monotonic() + timeout
    while True:
        states = stack.recorder.get("joint_state")[-10:]
        q = np.array([s["position"] for s in states])
        if len(states) == 10 and not any(moving(s) for s in states) and np.ptp(q, 0).max() == 0:
            return q[-1]
        if time.monotonic() > deadline:
            raise AssertionError(f"the arm is not at rest after {timeout} s")
        time.sleep(0.02)


def line(q: np.ndarray, dz: float = 0.06, n: int = 20) -> list[list[float]]:
    """A straight tool path from the tool position of `q`, down and sideways by `dz` m."""
    p = MODEL.fk_position(q)
    return (p + np.outer(np.linspace(0.0, 1.0, n), [0.0, -0.5 * dz, -dz])).tolist()


def long_path(q: np.ndarray, nodes: int, dz: float = 0.06) -> list[list[float]]:
    """`nodes` nodes along the same line (a maximum-size plan query)."""
    return line(q, dz, nodes)


def moving(state: dict, threshold: float = 0.0) -> bool:
    """True when any joint of a joint state moves faster than `threshold` (rad/s)."""
    return bool(np.max(np.abs(state["velocity"])) > threshold)


def still_since(stack, t: float) -> bool:
    """True when every joint state since monotonic `t` reports zero velocity and one pose."""
    states = stack.recorder.get("joint_state", t)
    if not states:
        return False
    q = np.array([s["position"] for s in states])
    return not any(moving(s) for s in states) and float(np.ptp(q, axis=0).max()) == 0.0


def rest_stamp(stack, since: float, timeout: float = 10.0) -> float:
    """The robot's stamp of its first joint state (arrived after monotonic `since`) from which
    it stays at rest: the robot's clock, not this (possibly busy) process's arrival times."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        states = stack.recorder.get("joint_state", since)
        moving_at = [i for i, m in enumerate(states) if moving(m)]
        after = states[moving_at[-1] + 1 :] if moving_at else states
        if len(after) >= 20:  # 0.2 s of states at rest
            return float(after[0]["stamp"])
        time.sleep(0.05)
    raise AssertionError("the arm did not come to rest")
