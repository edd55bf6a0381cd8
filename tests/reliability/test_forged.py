"""Forged traffic without access control (issue 14): a third zenoh session publishing commands,
states and estop resets on the robot's keys moves nothing and poisons nothing."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from bridge_support import wait_for, wait_moving
from reliability_support import MODEL, arm_q, line, moving, still_since

from springline.bridge.zenoh_config import open_session


@pytest.fixture(scope="module")
def stack(module_stacks):
    return module_stacks()


@pytest.fixture(scope="module")
def third(stack):
    """A third session, connected to the bridge like the reviewer's."""
    from bridge_support import endpoint

    session = open_session([], [endpoint(stack.bridge_port)])
    time.sleep(0.5)
    yield session
    session.close()


def forged_command(q: np.ndarray, execution: str, seq: int = 10**6) -> str:
    """A joint command that would turn joint 1 at 0.6 rad/s (0.315 rad in the reviewer's run)."""
    from springline.schemas.robot import JointCommand

    v = np.zeros(7)
    v[0] = 0.6
    return JointCommand(
        stamp=time.time(),
        seq=seq,
        execution=execution,
        name=MODEL.joint_names,
        position=q.tolist(),
        velocity=v.tolist(),
    ).model_dump_json()


def flood(session, robot: str, body_of, seconds: float) -> int:
    """Publish forged commands at 100 Hz for `seconds`; return how many."""
    key = f"springline/v1/robots/{robot}/joint_command"
    n, end = 0, time.monotonic() + seconds
    while time.monotonic() < end:
        n += 1
        session.put(key, body_of(n))
        time.sleep(0.01)
    return n


def test_a_forged_command_moves_the_idle_robot_not_at_all(stack, third) -> None:
    since = time.monotonic()
    q = arm_q(stack)
    sent = flood(third, stack.robot, lambda n: forged_command(q, "forged", 10**6 + n), 0.5)
    refused = wait_for(
        lambda: (
            len(stack.recorder.get("refusals", since)) >= sent
            and stack.recorder.get("refusals", since)
        ),
        10,
        "every forged command refused",
    )
    assert all("no execution announced" in r["reason"] for r in refused)
    time.sleep(0.1)
    assert still_since(stack, since)
    np.testing.assert_array_equal(arm_q(stack), q)


def test_a_forged_command_during_an_execution_is_refused(stack, third) -> None:
    since = time.monotonic()
    q = arm_q(stack)
    plan, err = stack.query("execute", {"reproduction": line(q), "speed_scale": 0.5})
    assert err is None, err
    execution = plan["execution"]
    wait_moving(stack, since)
    # the execution id is public (status); the forger copies it, and another one
    copied = flood(third, stack.robot, lambda n: forged_command(q, execution, 10**9 + n), 0.3)
    other = flood(third, stack.robot, lambda n: forged_command(q, "e-other", 10**9 + n), 0.2)
    final = stack.wait_done(execution, timeout=60)
    assert final["state"] == "done", final
    assert final["tracking_error"] < 1e-3
    refused = stack.recorder.get("refusals", since)
    reasons = [r["reason"] for r in refused]
    assert sum("not the bridge" in r for r in reasons) == copied
    assert sum("not the announced" in r for r in reasons) == other
    assert len(refused) == copied + other  # not one of the bridge's own commands
    # the arm went where the plan said: joint 1 was not turned by the forged 0.6 rad/s
    np.testing.assert_allclose(arm_q(stack), plan["joint_path"][-1], atol=2e-3)


def test_a_forged_joint_state_poisons_nothing(stack, third) -> None:
    from springline.schemas.robot import JointState

    q = arm_q(stack)
    fake = q.copy()
    fake[0] += 0.3
    key = f"springline/v1/robots/{stack.robot}/joint_state"
    for stamp, seq in ((1e12, 4611686018427387904), (time.time(), 4611686018427387904)):
        msg = JointState(
            stamp=stamp,
            seq=seq,
            name=MODEL.joint_names,
            position=fake.tolist(),
            velocity=[0.0] * 7,
        )
        third.put(key, msg.model_dump_json())
    time.sleep(0.3)
    plan, err = stack.query("plan", {"reproduction": line(q)})
    assert err is None, err
    np.testing.assert_allclose(plan["start_position"], q, atol=1e-9)
    # and the bridge counted both in its status
    plan, err = stack.query("execute", {"reproduction": line(q, 0.01, 5), "speed_scale": 0.5})
    assert err is None, err
    final = stack.wait_done(plan["execution"], timeout=60)
    assert final["state"] == "done", final
    assert final["rejected_states"] == 2, final
    np.testing.assert_allclose(plan["start_position"], q, atol=1e-9)


def test_a_reset_right_after_an_estop_never_lets_the_arm_move_on(stack, third) -> None:
    q = arm_q(stack)
    body = {"reproduction": line(q, 0.08, 30), "speed_scale": 1.0}
    since = time.monotonic()
    plan, err = stack.query("execute", body)
    assert err is None, err
    wait_moving(stack, since)
    estop_key = f"springline/v1/robots/{stack.robot}/estop"
    third.put(estop_key, '{"source": "operator"}')
    third.put(estop_key, '{"reset": true}')  # at once: the execution still runs
    final = stack.wait_done(plan["execution"], timeout=10)
    assert final["state"] == "stopped" and final["message"] == "emergency stop", final
    time.sleep(0.3)
    statuses = stack.recorder.get("status", since)
    refused = [s for s in statuses if s["message"].startswith("emergency stop reset refused")]
    assert refused and refused[0]["estop"], [s["message"] for s in statuses]
    after = [s for s in stack.recorder.get("joint_state", since) if s["stamp"] > final["stamp"]]
    assert after and not any(moving(s) for s in after), "the arm moved on after the estop"
    # still latched: motion refused, until a reset while nothing runs and nothing moves
    _, refusal = stack.query("execute", body)
    assert refusal["type"].endswith("estop"), refusal
    t_reset = time.monotonic()
    third.put(estop_key, '{"reset": true}')
    wait_for(
        lambda: any(
            s["message"] == "emergency stop reset" for s in stack.recorder.get("status", t_reset)
        ),
        10,
        "the reset accepted once the arm is at rest",
    )
    plan, err = stack.query("execute", {**body, "reproduction": line(arm_q(stack), 0.01, 5)})
    assert err is None, err
    assert stack.wait_done(plan["execution"], timeout=60)["state"] == "done"


def test_the_estop_cli_latches_and_resets_on_the_reset_key(stack) -> None:
    import subprocess

    from bridge_support import endpoint, springline

    def run(*args: str) -> subprocess.CompletedProcess:
        cmd = springline("estop", *args, "--connect", endpoint(stack.bridge_port))
        return subprocess.run(cmd, capture_output=True, text=True, timeout=60)

    arm_q(stack)  # at rest: a reset is not refused for motion
    latched = run("--source", "test")
    assert latched.returncode == 0, latched.stderr
    assert json.loads(latched.stdout)["estop"] is True
    q = arm_q(stack)
    _, err = stack.query("execute", {"reproduction": line(q, 0.01, 5)})
    assert err is not None and err["status"] == 409 and "estop/reset" in err["detail"], err
    reset = run("--reset")
    assert reset.returncode == 0, reset.stderr
    status = json.loads(reset.stdout)
    assert status["estop"] is False and status["message"] == "emergency stop reset"
    plan, err = stack.query("execute", {"reproduction": line(q, 0.01, 5), "speed_scale": 0.5})
    assert err is None, err
    assert stack.wait_done(plan["execution"], timeout=60)["state"] == "done"
