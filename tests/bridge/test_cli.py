"""The robot side's CLI as real processes: fk, ik, robot, plan; execute against a real bridge.

JSON in, JSON out, refusals as problem documents with their exit codes; `execute` runs to
done, is cancelled by Ctrl-C (SIGINT), and says so when no bridge answers.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time

import numpy as np
import pytest
from bridge_support import endpoint, free_port, springline, wait_for, wait_moving

from springline.bridge.model import RobotModel

MODEL = RobotModel("jaco2")


def run(*args: str, stdin: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        springline(*args), input=stdin, capture_output=True, text=True, timeout=120
    )


def test_fk_then_ik_round_trip(tmp_path) -> None:
    rows = [MODEL.rest.tolist(), (MODEL.rest + 0.05).tolist()]
    fk = run("fk", "--robot", "jaco2", "-", stdin=json.dumps(rows))
    assert fk.returncode == 0, fk.stderr
    poses = json.loads(fk.stdout)
    assert len(poses) == 2 and len(poses[0]) == 7
    np.testing.assert_allclose(poses[0][:3], MODEL.fk_position(MODEL.rest), atol=1e-12)
    file = tmp_path / "poses.json"
    file.write_text(json.dumps(poses))
    ik = run("ik", "--robot", "jaco2", str(file), stdin="")
    assert ik.returncode == 0, ik.stderr
    joints = np.array(json.loads(ik.stdout))
    assert joints.shape == (2, 7)
    back = [MODEL.fk_position(q) for q in joints]
    np.testing.assert_allclose(back, np.array(poses)[:, :3], atol=1e-4)


def test_ik_refuses_an_unreachable_row_with_its_index() -> None:
    p = MODEL.fk_position(MODEL.rest).tolist()
    out = run("ik", "--robot", "jaco2", "-", stdin=json.dumps([p, [3.0, 0.0, 0.0]]))
    assert out.returncode == 2
    doc = json.loads(out.stderr)
    assert doc["type"].endswith("unreachable") and doc["errors"][0]["loc"] == [1]


def test_fk_refuses_bad_rows() -> None:
    out = run("fk", "--robot", "jaco2", "--position-only", "-", stdin="[[1, 2, 3]]")
    assert out.returncode == 2 and json.loads(out.stderr)["errors"][0]["loc"] == [0]
    out = run("fk", "--robot", "nope", "-", stdin="[[1, 2, 3]]")
    assert out.returncode == 2


def test_bridge_refuses_to_start_without_the_kinova_library(tmp_path) -> None:
    out = subprocess.run(
        springline(
            "bridge",
            "--driver",
            "kinova",
            "--kinova-lib",
            str(tmp_path / "missing.so"),
            "--listen",
            endpoint(free_port()),
        ),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 1
    doc = json.loads(out.stderr.strip().splitlines()[-1])
    assert doc["type"].endswith("driver") and "not loadable" in doc["detail"]


def short_path(q: np.ndarray, n: int = 5, dz: float = 0.03) -> list[list[float]]:
    """A short straight tool path from the tool position of `q`, down by `dz` metres."""
    p = MODEL.fk_position(q)
    return (p + np.outer(np.linspace(0.0, 1.0, n), [0.0, -0.5 * dz, -dz])).tolist()


def test_robot_prints_the_model() -> None:
    out = run("robot", "--robot", "jaco2", stdin="")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["name"] == "jaco2" and info["joint_names"] == MODEL.joint_names
    assert info["tool_frame"] == MODEL.tool_frame
    for key in ("lower", "upper", "velocity", "acceleration", "jerk"):
        assert info["limits"][key] == getattr(MODEL.limits, key).tolist()
    assert info["rest"] == MODEL.rest.tolist()
    bad = run("robot", "--robot", "nope", stdin="")
    assert bad.returncode == 2 and json.loads(bad.stderr)["errors"][0]["loc"] == ["robot"]


def test_plan_from_the_rest_posture_passes_through_the_nodes() -> None:
    path = short_path(MODEL.rest)
    out = run("plan", "-", stdin=json.dumps({"reproduction": path}))
    assert out.returncode == 0, out.stderr
    plan = json.loads(out.stdout)
    assert plan["joint_names"] == MODEL.joint_names and plan["duration"] > 0
    np.testing.assert_allclose(plan["start_position"], MODEL.rest)
    np.testing.assert_allclose(MODEL.fk_path(np.array(plan["joint_path"])), path, atol=1e-3)


def test_plan_from_the_initial_position(tmp_path) -> None:
    q0 = MODEL.rest + 0.1
    file = tmp_path / "request.json"
    file.write_text(json.dumps({"reproduction": short_path(q0), "initial_position": q0.tolist()}))
    out = run("plan", str(file), stdin="")
    assert out.returncode == 0, out.stderr
    np.testing.assert_allclose(json.loads(out.stdout)["start_position"], q0)


def test_plan_refuses_invalid_input_with_exit_2() -> None:
    cases = [
        ("not json", []),
        ('{"reproduction": [[0.1, 0.2]]}', ["reproduction"]),
        ('{"reproduction": [[0.2, -0.3, 0.75]], "speed_scale": 2}', ["speed_scale"]),
        ('{"reproduction": [[0.2, -0.3, 0.75]], "initial_position": [1, 2]}', ["initial_position"]),
    ]
    for stdin, loc in cases:
        out = run("plan", "-", stdin=stdin)
        assert out.returncode == 2, (stdin, out.stderr)
        doc = json.loads(out.stderr)
        assert doc["type"].endswith("invalid-input") and doc["errors"][0]["loc"] == loc, stdin


def test_plan_refuses_a_stored_reproduction_and_points_to_execute_dry_run() -> None:
    out = run("plan", "-", stdin='{"reproduction": {"skill": "s", "reproduction_id": "r"}}')
    assert out.returncode == 2
    assert "springline execute --dry-run" in json.loads(out.stderr)["detail"]


def test_plan_refuses_an_unreachable_path_with_exit_3() -> None:
    path = short_path(MODEL.rest)
    far = (np.array(path[-1]) + np.array([3.0, 0.0, 0.0])).tolist()
    out = run("plan", "-", stdin=json.dumps({"reproduction": [*path, far]}))
    assert out.returncode == 3, out.stderr
    doc = json.loads(out.stderr)
    assert doc["status"] == 422 and not doc["type"].endswith("invalid-input")
    from springline.bridge.planner import PLANNING_TITLES

    kind = doc["type"].rsplit("/", 1)[-1]
    assert doc["title"] == PLANNING_TITLES[kind]
    assert doc["errors"][0]["loc"] == ["reproduction", len(path)]


# -- execute, against a real bridge and mock robot (their own processes) ------------------


@pytest.fixture(scope="module")
def stack(module_stacks):
    return module_stacks()


def arm_q(stack) -> np.ndarray:
    return np.array(stack.recorder.get("joint_state")[-1]["position"])


def execute(stack, *args: str) -> list[str]:
    """The `springline execute` command line against `stack`'s bridge."""
    return springline("execute", "--connect", endpoint(stack.bridge_port), "--timeout", "30", *args)


def test_execute_runs_to_done(stack) -> None:
    request = {"reproduction": short_path(arm_q(stack)), "speed_scale": 0.5}
    out = subprocess.run(
        execute(stack, "-"), input=json.dumps(request), capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    final = json.loads(out.stdout)  # stdout is not a terminal: only the final status
    assert final["state"] == "done" and final["progress"] == 1.0
    assert final["execution"] in out.stderr  # the plan summary names it
    assert stack.recorder.final_status(final["execution"])["state"] == "done"


def test_execute_dry_run_prints_the_plan_and_moves_nothing(stack) -> None:
    request = {"reproduction": short_path(arm_q(stack))}
    out = subprocess.run(
        execute(stack, "--dry-run", "--quiet", "-"),
        input=json.dumps(request),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    plan = json.loads(out.stdout)
    assert plan["dry_run"] and len(plan["joint_path"]) == len(request["reproduction"])
    assert out.stderr == ""  # --quiet: no summary
    assert stack.recorder.final_status(plan["execution"]) is None


def test_execute_passes_on_the_bridges_refusals(stack) -> None:
    far = (MODEL.fk_position(arm_q(stack)) + np.array([3.0, 0.0, 0.0])).tolist()
    out = subprocess.run(
        execute(stack, "-"),
        input=json.dumps({"reproduction": [far]}),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 3, out.stderr
    doc = json.loads(out.stderr)
    assert doc["status"] == 422 and doc["errors"][0]["loc"][0] == "reproduction"
    out = subprocess.run(
        execute(stack, "-"),
        input='{"reproduction": []}',
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2 and json.loads(out.stderr)["type"].endswith("invalid-input")


def test_ctrl_c_cancels_the_execution(stack, tmp_path) -> None:
    q = arm_q(stack)
    p = MODEL.fk_position(q)
    s = np.concatenate([np.linspace(0, 1, 15), np.linspace(1, 0, 15)[1:]])
    path = (p + np.outer(s, [0.0, -0.05, -0.1])).tolist()
    file = tmp_path / "request.json"
    file.write_text(json.dumps({"reproduction": path, "speed_scale": 0.2}))
    since = time.monotonic()
    proc = subprocess.Popen(
        execute(stack, str(file)), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        wait_moving(stack, since, timeout=90)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 6, stderr
    final = json.loads(stdout)
    assert final["state"] == "stopped" and final["message"] == "cancelled"
    assert final["progress"] < 1.0 and "cancelling" in stderr


def test_execute_without_a_bridge_exits_7() -> None:
    out = subprocess.run(
        springline("execute", "--connect", endpoint(free_port()), "--timeout", "1", "-"),
        input='{"reproduction": [[0.2, -0.3, 0.75]]}',
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 7
    assert json.loads(out.stderr)["type"].endswith("no-bridge")


def test_execute_refused_under_an_emergency_stop_exits_8(stack) -> None:
    stack.put("estop", {"source": "test"})
    try:
        wait_for(lambda: any(s.get("estop") for s in stack.recorder.get("status")), 30, "estop")
        out = subprocess.run(
            execute(stack, "-"),
            input=json.dumps({"reproduction": short_path(arm_q(stack))}),
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert out.returncode == 8, out.stderr
        assert json.loads(out.stderr)["type"].endswith("estop")
    finally:
        stack.put("estop", {"reset": True})
