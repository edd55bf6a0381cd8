"""`springline urdf`: the robot's URDF on standard output, as RViz and friends read it."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from springline.bridge.model import RobotModel, urdf_text

ROOT = Path(__file__).resolve().parents[2]


def test_urdf_prints_the_bridge_model() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "springline.cli", "urdf", "--robot", "jaco2"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout == urdf_text("jaco2")
    root = ET.fromstring(done.stdout)
    assert root.tag == "robot"
    revolute = [j.get("name") for j in root.iter("joint") if j.get("type") == "revolute"]
    assert revolute == RobotModel("jaco2").joint_names


def test_urdf_refuses_an_unknown_robot() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "springline.cli", "urdf", "--robot", "ur5"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert done.returncode == 2
    assert "jaco2" in done.stderr
