"""examples/04_execute_on_mock_robot.py runs (on the first nodes of the box-opening path),
reading the recording from the folder SPRINGLINE_DATA names."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from bridge_support import REPO


def test_example_executes_on_the_mock_robot(data_dir: Path, tmp_path: Path) -> None:
    # only the recording 04 reads: a folder the lookup would pass over if it wanted all of them
    shutil.copy(data_dir / "jaco_box_pushing.h5", tmp_path / "jaco_box_pushing.h5")
    script = REPO / "examples" / "04_execute_on_mock_robot.py"
    out = subprocess.run(
        [sys.executable, str(script), "--limit", "8"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "SPRINGLINE_DATA": str(tmp_path)},
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "done: tool" in out.stdout and "mm from the last node" in out.stdout


def test_example_refuses_a_springline_data_without_the_recording(tmp_path: Path) -> None:
    script = REPO / "examples" / "04_execute_on_mock_robot.py"
    out = subprocess.run(
        [sys.executable, str(script), "--limit", "8"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "SPRINGLINE_DATA": str(tmp_path)},
    )
    assert out.returncode == 1, out.stdout + out.stderr
    assert "jaco_box_pushing.h5" in out.stderr and str(tmp_path) in out.stderr
