"""The `springline` command: JSON in, JSON out, problem documents and exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from support.problems import README_EXAMPLE, readme_example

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


def test_the_shared_readme_example_is_the_readmes() -> None:
    import ast
    import re

    text = (ROOT / "README.md").read_text()
    literal = re.search(r"Problem\.model_validate\(\n(.*?)\n\)\n", text, flags=re.S)
    assert literal, "README.md no longer builds its example with Problem.model_validate"
    assert ast.literal_eval(literal.group(1)) == README_EXAMPLE


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("constraints", 1, "center", 0), 1e50),
        (("demonstrations", 0, "points", 2, 0), 1e308),
        (("stretch",), 1e20),
        (("obstacles", 0, "radius"), 1e155),
    ],
)
def test_extreme_values_exit_2_naming_the_field_without_a_traceback(
    path: tuple[str | int, ...], value: float
) -> None:
    bad = readme_example()
    target = bad
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    done = springline("solve", "-", stdin=json.dumps(bad))
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    doc = json.loads(done.stderr)
    assert list(path) in [e["loc"] for e in doc["errors"]]


def test_ill_conditioned_exits_5() -> None:
    """A solve the engine cannot certify (forced here: every QP solve fails) exits 5 with
    the ill-conditioned problem document, not 1 with a traceback."""
    script = (
        "from springline.engine import SolverFailedError\n"
        "from springline.engine.qp import QP\n"
        "def fails(*a, **k):\n"
        "    raise SolverFailedError('no solver met the KKT check (piqp: 1.0e-02)')\n"
        "QP.solve = fails\n"
        "from springline.cli.main import app\n"
        "app(prog_name='springline', args=['solve', '-'])\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script],
        input=json.dumps(README_EXAMPLE),
        capture_output=True,
        text=True,
        timeout=240,
        cwd=ROOT,
    )
    assert done.returncode == 5, done.stderr
    assert "Traceback" not in done.stderr
    doc = json.loads(done.stderr)
    assert doc["type"].endswith("ill-conditioned") and doc["status"] == 422
    assert doc["errors"][0]["loc"]


@pytest.mark.parametrize(
    ("stdin", "args", "loc"),
    [
        ("{not json", (), ["body"]),
        (json.dumps({**README_EXAMPLE, "bend": -1.0}), (), ["bend"]),
        (json.dumps(README_EXAMPLE), ("--levels", "0.5,x"), ["levels"]),
    ],
)
def test_plot_refusals_are_problem_documents(
    tmp_path: Path, stdin: str, args: tuple[str, ...], loc: list
) -> None:
    done = springline("plot", "-", "-o", str(tmp_path / "fig.png"), *args, stdin=stdin)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert loc in [e["loc"] for e in json.loads(done.stderr)["errors"]]
