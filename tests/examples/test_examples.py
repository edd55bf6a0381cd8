"""Every numbered example runs to completion on the recordings in the repository, skipping
nothing (04, which starts the robot processes, is run by tests/bridge/test_example.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("0*.py"))
OWN = [p for p in EXAMPLES if not p.name.startswith("04_")]  # 04 needs the robot processes
ENV = {k: v for k, v in os.environ.items() if k != "SPRINGLINE_DATA"}
"""The repository's own data/, whatever the caller's environment points at."""


@pytest.mark.parametrize("path", OWN, ids=[p.stem for p in OWN])
def test_example_runs(path: Path) -> None:
    done = subprocess.run(
        [sys.executable, str(path)], capture_output=True, text=True, timeout=300, cwd=ROOT, env=ENV
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip()
    assert "skipped" not in done.stdout.lower()


@pytest.mark.parametrize("name", ["03_obstacle_pruning.py", "05_jaco_box_confidence.py"])
def test_example_honours_springline_data(name: str, tmp_path: Path) -> None:
    """A folder named by SPRINGLINE_DATA is the one read: empty, the example fails saying so."""
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / name)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env={**ENV, "SPRINGLINE_DATA": str(tmp_path)},
    )
    assert done.returncode == 1, done.stdout + done.stderr
    assert str(tmp_path) in done.stderr and "SPRINGLINE_DATA is set" in done.stderr
