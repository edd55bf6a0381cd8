"""`springline demo`: service, bridge and mock robot as processes, the box-opening task end to
end (skill stored over HTTP, reproduced and stored, fetched by the bridge over zenoh,
executed on the mock robot)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from springline.engine.examples import DataMissing, data_dir

ROOT = Path(__file__).resolve().parents[2]


def test_demo_runs_the_box_opening_task_end_to_end(tmp_path: Path) -> None:
    try:
        data_dir()
    except DataMissing as exc:
        pytest.skip(str(exc))
    out = tmp_path / "demo"
    done = subprocess.run(
        [sys.executable, "-m", "springline.cli", "demo", "--output", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    assert report["state"] == "done", report
    assert report["joint_limit_violations"] == 0
    assert report["final_tool_error_m"] < 1e-3
    assert (out / "report.png").read_bytes()[:4] == b"\x89PNG"
