"""Every numbered example runs to completion (and skips cleanly without the recordings)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("0*.py"))
OWN = [p for p in EXAMPLES if not p.name.startswith("04_")]  # 04 needs the robot processes


@pytest.mark.parametrize("path", OWN, ids=[p.stem for p in OWN])
def test_example_runs(path: Path) -> None:
    done = subprocess.run(
        [sys.executable, str(path)], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip()
