"""End to end on loopback: the bridge and the mock robot as their own processes.

Execute (a 50-node reduction of) the real box-opening demonstration; plan and dry-run refusals;
one execution at a time; cancel as a controlled stop within the limits; emergency stop.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from bridge_support import (
    TEST_COMMAND_TIMEOUT,
    assert_states_within_limits,
    wait_for,
    wait_moving,
)

from springline.bridge.model import RobotModel

MODEL = RobotModel("jaco2")
PERIOD = 0.01


@pytest.fixture(scope="module")
def stack(module_stacks, box_opening):
    _, q0 = box_opening
    return module_stacks(mock_initial=q0)


def current_q(stack) -> np.ndarray:
    return np.array(stack.recorder.get("joint_state")[-1]["position"])


def out_and_back(stack, dz: float = 0.08, n: int = 20) -> list[list[float]]:
    """A short tool path from where the arm is: down and back up."""
    p = MODEL.fk_position(current_q(stack))
    s = np.concatenate([np.linspace(0, 1, n), np.linspace(1, 0, n)[1:]])
    return (p + np.outer(s, [0.0, -0.5 * dz, -dz])).tolist()


def moving(msg: dict) -> bool:
    return bool(np.max(np.abs(msg["velocity"])) > 0.0)


def commands_of(stack, execution: str) -> list[dict]:
    return [c for c in stack.recorder.get("joint_command") if c["execution"] == execution]


def check_commands(cmds: list[dict]) -> None:
    """Numbered and stamped in order, finite, within velocity limits and acceleration per period."""
    assert cmds
    seq = [c["seq"] for c in cmds]
    assert seq == sorted(seq) and len(set(seq)) == len(seq)
    stamps = [c["stamp"] for c in cmds]
    assert stamps == sorted(stamps)
    v = np.array([c["velocity"] for c in cmds])
    assert np.all(np.isfinite(v))
    assert np.all(np.abs(v) <= MODEL.limits.velocity)
    dv = np.abs(np.diff(v, axis=0))
    # every step of the stream respects the acceleration bound (commands are sent with
    # congestion control DROP, so compare only consecutive numbers), except the final zero of
    # an emergency stop, which is meant to be abrupt
    consecutive = np.diff(seq)[:-1] == 1
    assert np.all(dv[:-1][consecutive] <= MODEL.limits.acceleration * PERIOD + 1e-9)
    assert all(c["name"] == MODEL.joint_names for c in cmds)


def test_dry_run_plans_and_moves_nothing(stack, box_opening) -> None:
    path, _ = box_opening
    since = time.monotonic()
    plan, err = stack.query(
        "execute", {"reproduction": path.tolist(), "orientation": "free", "dry_run": True}
    )
    assert err is None
    assert plan["dry_run"] and plan["duration"] > 0
    assert plan["joint_names"] == MODEL.joint_names and len(plan["joint_path"]) == len(path)
    assert plan["max_ik_residual"] < 1e-4
    assert len(plan["times"]) == len(path) and plan["times"] == sorted(plan["times"])
    time.sleep(0.2)
    assert not commands_of(stack, plan["execution"])
    assert not [c for c in stack.recorder.get("joint_command", since)]


def test_unreachable_node_is_refused_with_its_index(stack) -> None:
    q = current_q(stack)
    bend = np.array([0, 1, 0, 1, 0, 1, 0]) * 0.05
    path = [MODEL.fk_position(q + k * bend).tolist() for k in (1, 2)] + [[1.5, 1.5, 1.5]]
    plan, err = stack.query("plan", {"reproduction": path, "orientation": "free"})
    assert plan is None
    assert err["type"].endswith("unreachable") and err["status"] == 422
    assert err["errors"][0]["loc"] == ["reproduction", 2]
    assert "node 2" in err["detail"]


def test_invalid_request_is_refused_with_its_location(stack) -> None:
    _, err = stack.query("execute", {"reproduction": [[0.1, 0.2, 0.3]], "speed_scale": 2})
    assert err["status"] == 422 and err["type"].endswith("invalid-input")
    assert [e["loc"] for e in err["errors"]] == [["speed_scale"]]
    _, err = stack.query("plan", {"reproduction": [[0.1, 0.2]]})
    assert [e["loc"] for e in err["errors"]] == [["reproduction"]]
    _, err = stack.query("execute", "not json")
    assert err["status"] == 422


def test_execute_box_opening_on_the_mock_robot(stack, box_opening) -> None:
    path, _ = box_opening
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
    assert final["period_p50"] == pytest.approx(PERIOD, abs=1e-3)
    check_commands(commands_of(stack, plan["execution"]))
    assert not stack.recorder.get("refusals", since), "the mock robot refused a command"
    running = [s for s in stack.recorder.get("status", since) if s["state"] == "running"]
    progress = [s["progress"] for s in running]
    assert progress == sorted(progress) and progress[-1] > 0.5


def test_one_execution_at_a_time_and_cancel_is_a_controlled_stop(stack) -> None:
    since = time.monotonic()
    body = {"reproduction": out_and_back(stack), "orientation": "hold", "speed_scale": 1.0}
    plan, err = stack.query("execute", body)
    assert err is None, err
    wait_moving(stack, since)
    for _ in range(3):  # planning while streaming (separate models, no interference)
        other, err = stack.query("plan", body)
        assert err is None and other["execution"] != plan["execution"]
    _, busy = stack.query("execute", body)
    assert busy is not None, stack.recorder.final_status(plan["execution"])
    assert busy["status"] == 409 and busy["type"].endswith("busy")
    reply, err = stack.query("cancel", {})
    assert err is None and reply["cancelled"] and reply["execution"] == plan["execution"]
    final = stack.wait_done(plan["execution"], timeout=30)
    assert final["state"] == "stopped" and final["message"] == "cancelled"
    cmds = commands_of(stack, plan["execution"])
    check_commands(cmds)
    assert not moving(cmds[-1])
    time.sleep(0.1)
    assert_states_within_limits(stack.recorder.get("joint_state", since))
    assert not stack.recorder.get("refusals", since)


def test_emergency_stop_halts_within_one_period_and_latches(stack) -> None:
    since = time.monotonic()
    body = {"reproduction": out_and_back(stack), "orientation": "hold", "speed_scale": 1.0}
    plan, err = stack.query("execute", body)
    assert err is None, err
    execution = plan["execution"]
    wait_moving(stack, since)
    stack.put("estop", {"source": "test"})
    final = stack.wait_done(execution, timeout=10)
    assert final["state"] == "stopped" and final["message"] == "emergency stop" and final["estop"]
    time.sleep(0.2)
    # the bridge stamps the moment it received the estop on its "latched" status
    latched = [
        s for s in stack.recorder.get("status", since) if s["message"] == "emergency stop latched"
    ]
    assert latched
    t_estop = latched[0]["stamp"]
    late = [c for c in commands_of(stack, execution) if c["stamp"] > t_estop + PERIOD]
    assert not any(moving(c) for c in late), "a moving command after one period"
    assert not moving(commands_of(stack, execution)[-1])
    # the arm itself stands still once the stop is through (its own estop or the zero command)
    states = [
        s for s in stack.recorder.get("joint_state", since) if s["stamp"] > final["stamp"] + PERIOD
    ]
    assert states and not any(moving(s) for s in states)
    q = np.array([s["position"] for s in states])
    assert np.ptp(q, axis=0).max() == 0.0, "the arm moved after the emergency stop"
    # latched: motion refused until reset
    _, refused = stack.query("execute", body)
    assert refused["status"] == 409 and refused["type"].endswith("estop")
    stack.put("estop", {"reset": True})
    wait_for(
        lambda: any(
            s["message"] == "emergency stop reset" for s in stack.recorder.get("status", since)
        ),
        10,
        "estop reset",
    )
    since = time.monotonic()
    plan, err = stack.query("execute", {**body, "reproduction": body["reproduction"][:5]})
    assert err is None, err
    final = stack.wait_done(plan["execution"], timeout=30)
    assert final["state"] == "done" and final["message"] == "", final
    assert final["tracking_error"] < 1e-3
    wait_moving(stack, since)


def at_rest(stack) -> float:
    """Wait until the arm reports rest (the end of an earlier test's ramp may still be in
    flight: its last states trail the final status); the monotonic time from then on."""
    start = time.monotonic()
    wait_for(
        lambda: (r := stack.recorder.get("joint_state", start)) and not moving(r[-1]),
        10,
        "the arm at rest",
    )
    return time.monotonic()


def test_out_of_limit_command_is_refused_by_the_mock_robot(stack) -> None:
    since = at_rest(stack)
    q = current_q(stack)
    bad = {
        "stamp": time.time(),
        "seq": 10**9,
        "execution": "test",
        "name": MODEL.joint_names,
        "position": q.tolist(),
        "velocity": [3.0] + [0.0] * 6,
        "acceleration": [0.0] * 7,
    }
    with stack.announced("test"):
        stack.put_as_bridge("joint_command", bad)
        time.sleep(0.1)
    refusal = wait_for(lambda: stack.recorder.get("refusals", since), 10, "a refusal")[0]
    assert refusal["command_seq"] == 10**9 and "joint 1 velocity" in refusal["reason"]
    time.sleep(0.1)
    states = stack.recorder.get("joint_state", since)
    assert not any(moving(s) for s in states)
    np.testing.assert_allclose(states[-1]["position"], q)


def test_mock_robot_stops_when_commands_stop(stack) -> None:
    since = time.monotonic()
    q = current_q(stack)
    v = np.zeros(7)
    v[6] = 0.2  # joint 7, well inside its range
    cmd = {
        "stamp": time.time(),
        "seq": 1,
        "execution": "test-timeout",
        "name": MODEL.joint_names,
        "position": q.tolist(),
        "velocity": v.tolist(),
        "acceleration": [0.0] * 7,
    }
    with stack.announced("test-timeout"):
        stack.put_as_bridge("joint_command", cmd)  # one command, then silence
        wait_for(
            lambda: any(moving(s) for s in stack.recorder.get("joint_state", since)), 10, "motion"
        )
        wait_for(
            lambda: not moving(stack.recorder.get("joint_state", since)[-1]),
            10,
            "the robot to stop",
        )
    time.sleep(0.1)
    states = stack.recorder.get("joint_state", since)
    assert not moving(states[-1])
    moved = states[-1]["position"][6] - q[6]
    # it ran on the command for at most the command timeout plus two of its periods
    assert 0.0 < moved <= 0.2 * (TEST_COMMAND_TIMEOUT + 2 * PERIOD) + 1e-9
    np.testing.assert_allclose(states[-1]["position"][:6], q[:6])
