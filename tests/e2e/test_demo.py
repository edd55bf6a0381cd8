"""`springline demo`: service, bridge and mock robot as processes, the box-opening task end to
end (skill stored over HTTP, reproduced and stored, fetched by the bridge over zenoh,
executed on the mock robot), on the recordings in the repository; then what it reports:
report.json against the store and the engine's own answer, report.png, the printed summary."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from springline import engine
from springline.engine.examples import jaco_box_problem
from springline.schemas.service import StoredReproduction

ROOT = Path(__file__).resolve().parents[2]
SIGMA = 0.5
"""The demo's default constraint confidence."""


DEMO = [sys.executable, "-m", "springline.cli", "demo"]


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, dict[str, Any]]:
    """One run of the demo: its report folder, its standard output, report.json."""
    out = tmp_path_factory.mktemp("demo") / "demo"
    env = {k: v for k, v in os.environ.items() if k != "SPRINGLINE_DATA"}  # the repo's data/
    done = subprocess.run(
        [*DEMO, "--output", str(out), "--record", str(out / "recording")],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        env=env,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return out, done.stdout, json.loads((out / "report.json").read_text())


def test_demo_runs_the_box_opening_task_end_to_end(demo) -> None:
    _, _, report = demo
    assert report["state"] == "done", report
    ex = report["execution"]
    assert ex["state"] == "done" and ex["id"]
    assert ex["waypoints"] == 50 and ex["duration_s"] > 0
    assert ex["joint_limit_violations"] == 0 and ex["joint_states"] > 0
    assert ex["final_tool_error_m"] < 1e-3
    assert 0 <= ex["max_ik_residual_m"] < 1e-3
    assert ex["max_tracking_error_m"] is not None and ex["max_tracking_error_m"] >= 0
    assert ex["commands"] > 0
    for key in ("period_p50_s", "period_p99_s", "planning_ms", "max_path_deviation_m"):
        assert ex[key] is not None and ex[key] >= 0, key
    # the summary figures earlier readers take from the top level are the execution's
    for key in ("duration_s", "waypoints", "final_tool_error_m", "joint_limit_violations"):
        assert report[key] == ex[key]


def test_report_holds_what_the_service_stored(demo) -> None:
    out, _, report = demo
    from springline.service.store import SkillStore

    store = SkillStore(f"sqlite:///{out / 'skills.db'}")
    try:
        rep = report["reproduction"]
        skill = store.get_skill(report["skill"]["id"])
        stored = StoredReproduction.model_validate_json(store.get_reproduction(skill.id, rep["id"]))
    finally:
        store.close()
    assert skill.name == report["skill"]["name"] == "box-opening"
    assert stored.skill_id == skill.id == rep["skill_id"]
    result = stored.result
    assert rep["objective"] == result.objective and rep["confidence"] == result.confidence
    assert [c["id"] for c in rep["constraints"]] == [c.id for c in result.constraints]
    for row, c in zip(rep["constraints"], result.constraints, strict=True):
        # full precision: the JSON numbers are the stored ones, not rounded
        assert (row["dual"], row["u_upper"], row["confidence"]) == (c.dual, c.u_upper, c.confidence)
        assert (row["node"], row["active"], row["radius"]) == (c.node, c.active, c.radius)


def test_report_agrees_with_the_engine(demo) -> None:
    _, _, report = demo
    rep = report["reproduction"]
    mine = engine.solve(jaco_box_problem(confidence=SIGMA))
    assert rep["sigma"] == SIGMA and rep["nodes"] == len(mine.reproduction) == 50
    assert rep["objective"] == pytest.approx(mine.objective, rel=1e-6)
    assert rep["confidence"] == pytest.approx(mine.confidence, rel=1e-4, abs=1e-6)
    assert len(rep["constraints"]) == len(mine.constraints) == 50
    for row, c in zip(rep["constraints"], mine.constraints, strict=True):
        assert row["id"] == c.id and row["node"] == c.node
        assert row["dual"] == pytest.approx(c.dual, rel=1e-4, abs=1e-7), c.id
        assert row["u_upper"] == pytest.approx(
            c.u_upper, rel=1e-3, abs=2 * (c.u_upper_tol or 0) + 1e-6
        )
        assert row["confidence"] == pytest.approx(c.confidence, rel=1e-3, abs=1e-5), c.id
    shaping = [c.id for c in mine.constraints if c.active and c.dual > 1e-7]
    assert rep["shaping"] == shaping and shaping
    # the overall confidence is the least among the constraints that shape the reproduction
    least = min(r["confidence"] for r in rep["constraints"] if r["id"] in shaping)
    assert rep["confidence"] == pytest.approx(least)


def test_report_png_is_a_sane_figure(demo) -> None:
    out, _, _ = demo
    from PIL import Image

    png = out / "report.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 50_000  # four panels, not an empty canvas
    with Image.open(png) as im:
        width, height = im.size
        pixels = np.asarray(im.convert("RGB"), dtype=float)
    assert 1000 <= width <= 4000 and 700 <= height <= 4000
    assert pixels.std() > 20  # drawn on, not one colour


def test_printed_summary_is_rounded_for_people(demo) -> None:
    _, stdout, report = demo
    rep = report["reproduction"]
    assert report["skill"]["id"] in stdout and rep["id"] in stdout
    assert report["execution"]["id"] in stdout
    assert f"{rep['confidence']:.3f}" in stdout
    assert str(rep["confidence"]) not in stdout  # never the raw float
    long_numbers = re.findall(r"\d+\.\d{5,}", stdout)
    assert not long_numbers, long_numbers
    for cid in rep["shaping"]:
        assert re.search(rf"^\s+{cid}\s", stdout, flags=re.M), cid


def test_the_recording_of_the_demo_is_typed_and_complete(demo) -> None:
    """`demo --record`: the bridge's MCAP file opens in rosbags, every channel its ROS 2 type,
    and every command the bridge sent for the execution is in it."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    out, _, report = demo
    (path,) = sorted((out / "recording").glob("*.mcap"))
    store = get_typestore(Stores.ROS2_JAZZY)
    prefix = "/springline/jaco2/"  # ROS-style topics: /springline/<robot>/<key>
    types = {
        "joint_state": "sensor_msgs/msg/JointState",
        "joint_command": "sensor_msgs/msg/JointState",
        "plan": "trajectory_msgs/msg/JointTrajectory",
    }
    counts: dict[str, int] = {}
    finals = []
    with Reader(path) as reader:
        for conn in reader.connections:
            name = conn.topic.removeprefix(prefix)
            assert conn.msgtype == types.get(name, "std_msgs/msg/String"), conn.topic
        for conn, _t, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            name = conn.topic.removeprefix(prefix)
            counts[name] = counts.get(name, 0) + 1
            if name == "status":
                status = json.loads(msg.data)
                if status.get("state") in ("done", "stopped", "fault"):
                    finals.append(status)
    (final,) = finals
    assert final["state"] == "done" and final["execution"] == report["execution"]["id"]
    assert counts["joint_command"] == final["commands"] > 0
    assert counts["plan"] == 1 and counts["joint_state"] > 0
