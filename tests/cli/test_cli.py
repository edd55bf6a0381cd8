"""The `springline` command: JSON in, JSON out, problem documents and exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from springline.engine.examples import via_point_problem

ROOT = Path(__file__).resolve().parents[2]


def springline(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    """Run the installed command in a subprocess, as a user would."""
    return subprocess.run(
        [sys.executable, "-m", "springline.cli", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=240,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def problem_json() -> str:
    return via_point_problem().model_dump_json()


def test_solve_from_stdin_matches_the_library(problem_json: str) -> None:
    from springline import engine

    done = springline("solve", "-", stdin=problem_json)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    lib = engine.solve(via_point_problem())
    assert out["objective"] == pytest.approx(lib.objective, rel=1e-12)
    assert [c["id"] for c in out["constraints"]] == ["start", "via", "end"]
    assert out["constraints"][1]["dual"] == pytest.approx(3.0566068258, rel=1e-8)


def test_sensitivity_from_a_file(tmp_path: Path, problem_json: str) -> None:
    req = {
        "problem": json.loads(problem_json),
        "constraint": "via",
        "samples": 7,
        "reproductions": False,
    }
    f = tmp_path / "sweep.json"
    f.write_text(json.dumps(req))
    done = springline("sensitivity", str(f))
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert len(out["samples"]) == 7
    assert all(s["objective"] >= s["lower_bound"] - 1e-9 for s in out["samples"])
    assert "reproduction" not in out["samples"][0]


def test_invalid_input_exits_2_with_a_located_problem_document(problem_json: str) -> None:
    bad = json.loads(problem_json)
    bad["constraints"][1]["node"] = 99
    done = springline("solve", "-", stdin=json.dumps(bad))
    assert done.returncode == 2
    doc = json.loads(done.stderr)
    assert doc["status"] == 422
    assert ["constraints", 1, "node"] in [e["loc"] for e in doc["errors"]]
    assert done.stdout == ""


def test_malformed_json_exits_2() -> None:
    done = springline("solve", "-", stdin="{not json")
    assert done.returncode == 2
    assert json.loads(done.stderr)["status"] == 422


def test_infeasible_exits_3_naming_the_constraints(problem_json: str) -> None:
    bad = json.loads(problem_json)
    bad["constraints"].append({"id": "clash", "node": 0, "center": [5.0]})
    done = springline("solve", "-", stdin=json.dumps(bad))
    assert done.returncode == 3, done.stderr
    doc = json.loads(done.stderr)
    assert doc["type"].endswith("infeasible")
    assert {"start", "clash"} <= set(doc["constraints"])


def test_plot_writes_a_png(tmp_path: Path, problem_json: str) -> None:
    f = tmp_path / "p.json"
    f.write_text(problem_json)
    out = tmp_path / "fig.png"
    done = springline("plot", str(f), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_operation_has_a_command() -> None:
    from springline.cli.solve import COMMANDS
    from springline.schemas.operations import OPERATION_NAMES

    assert sorted(COMMANDS.values()) == sorted(OPERATION_NAMES)
