"""examples/04_execute_on_mock_robot.py runs (on the first nodes of the box-opening path)."""

from __future__ import annotations

import subprocess
import sys

from bridge_support import REPO


def test_example_executes_on_the_mock_robot(data_dir) -> None:
    script = REPO / "examples" / "04_execute_on_mock_robot.py"
    out = subprocess.run(
        [sys.executable, str(script), "--limit", "8"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "done: tool" in out.stdout and "mm from the last node" in out.stdout
