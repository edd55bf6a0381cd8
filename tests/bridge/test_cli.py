"""`springline fk` and `springline ik`: JSON rows in, JSON rows out, refusals documented."""

from __future__ import annotations

import json
import subprocess

import numpy as np
from bridge_support import springline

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
    from bridge_support import endpoint, free_port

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
