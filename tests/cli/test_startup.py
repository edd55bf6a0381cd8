"""A fast `springline` start: each command imports what it uses and nothing more.

Each check runs the command in a fresh interpreter and lists `sys.modules` once it has
finished, so lazy imports made while the command ran count too.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from springline.engine.examples import via_point_problem

MODULES_AFTER = """
import json, sys
from springline.cli.main import app
try:
    app({args!r}, prog_name="springline")
except SystemExit as exc:
    code = exc.code
else:
    code = 0
sys.stderr.write("\\nMODULES " + json.dumps({{"code": code, "modules": sorted(sys.modules)}}))
"""

NEVER_FOR_SOLVE = ("fastapi", "uvicorn", "zenoh", "starlette", "sqlalchemy", "matplotlib")
"""The service's web and store stacks, zenoh and plotting: `solve` uses none of them."""


def _loaded(code: str) -> tuple[int, set[str]]:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240)
    _, _, tail = done.stderr.rpartition("\nMODULES ")
    assert tail, done.stderr
    report = json.loads(tail)
    return report["code"], set(report["modules"])


def _top(modules: set[str]) -> set[str]:
    return {m.partition(".")[0] for m in modules}


@pytest.mark.parametrize("args", [["--help"], ["skills", "--help"], ["--version"]])
def test_help_imports_neither_numpy_scipy_nor_the_engine(args: list[str]) -> None:
    code, modules = _loaded(MODULES_AFTER.format(args=args))
    assert code == 0
    assert not {"numpy", "scipy", "httpx", "zenoh"} & _top(modules)
    assert not {m for m in modules if m.startswith("springline.engine")}


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> set[str]:
    problem = tmp_path_factory.mktemp("startup") / "problem.json"
    problem.write_text(via_point_problem().model_dump_json())
    code, modules = _loaded(MODULES_AFTER.format(args=["solve", str(problem)]))
    assert code == 0
    return modules


def test_solve_imports_no_service_front_end_zenoh_or_plotting(solved: set[str]) -> None:
    assert not set(NEVER_FOR_SOLVE) & _top(solved)


@pytest.fixture(scope="module")
def engine_alone() -> set[str]:
    """What `import springline.engine` imports by itself."""
    _, modules = _loaded(
        'import json, sys\nimport springline.engine\nsys.stderr.write("\\nMODULES " + '
        'json.dumps({"code": 0, "modules": sorted(sys.modules)}))'
    )
    return modules


def test_solve_imports_no_osqp_or_jinja2(solved: set[str], engine_alone: set[str]) -> None:
    """Neither the engine (its start is piqp, its fallback Clarabel) nor the CLI imports
    osqp or the jinja2 it brings."""
    assert not {"osqp", "jinja2"} & _top(engine_alone)
    assert not {"osqp", "jinja2"} & _top(solved)


def test_the_command_list_is_complete() -> None:
    """Lazy imports must not lose a command: `--help` lists every one of them."""
    done = subprocess.run(
        [sys.executable, "-m", "springline.cli", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=Path(__file__).resolve().parents[2],
    )
    assert done.returncode == 0, done.stderr
    for command in (
        "solve", "sensitivity", "family", "plot", "quickstart", "serve", "fk", "ik", "robot",
        "plan", "execute", "bridge", "mock-robot", "demo", "version", "skills", "health",
    ):  # fmt: skip
        assert f"  {command} " in done.stdout, command
