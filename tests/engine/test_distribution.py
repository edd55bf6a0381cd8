"""springline-engine is its own distribution: installed alone (with springline-schemas) into
a fresh virtual environment it brings none of the service's stack, solves there and finds the
recordings its wheel carries.
The engine functions leave process-wide state (the garbage collector) alone."""

from __future__ import annotations

import gc
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SERVICE_STACK = {"fastapi", "uvicorn", "eclipse-zenoh", "sqlalchemy", "psycopg", "psycopg-binary"}
UV = shutil.which("uv")

_PROBE = """
import importlib.metadata as md, json
import springline.engine
from springline.engine.examples import find_data_dir, via_point_problem
springline.engine.solve
from springline.engine.qp import ipm
rep = springline.engine.solve(via_point_problem())
kernel = ipm.kernel()
print(json.dumps({
    "kernel": kernel.__file__ if kernel is not None else None,
    "installed": sorted({d.metadata["Name"].lower() for d in md.distributions()}),
    "via_dual": next(c.dual for c in rep.constraints if c.id == "via"),
    "data": str(find_data_dir()),
}))
"""


def _uv(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    assert UV is not None
    return subprocess.run(
        [UV, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=120
    )


@pytest.mark.skipif(UV is None, reason="needs uv on PATH to build a fresh virtual environment")
def test_engine_installs_alone_without_the_service_stack(tmp_path: Path) -> None:
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("UV_", "VIRTUAL_ENV")) and k != "SPRINGLINE_DATA"
    }
    env["UV_PYTHON_DOWNLOADS"] = "never"
    venv = tmp_path / "venv"
    made = _uv("venv", "--quiet", "--python", sys.executable, str(venv), env=env)
    assert made.returncode == 0, made.stderr
    python = venv / "bin" / "python"
    # The project's pins, so that uv's cache usually holds every wheel already.
    pins = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["uv"]
    constraints = tmp_path / "constraints.txt"
    constraints.write_text("\n".join(pins["constraint-dependencies"]) + "\n")
    install = ["pip", "install", "--quiet", "--python", str(python), "-c", str(constraints)]
    members = ["./engine", "./schemas"]
    done = _uv(*install, "--offline", *members, env=env)
    if done.returncode != 0:  # not everything is cached: the registry is reachable
        done = _uv(*install, *members, env=env)
    assert done.returncode == 0, done.stderr

    probe = subprocess.run(
        [str(python), "-c", _PROBE],
        cwd=tmp_path,  # not the repository: only what is installed is importable
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert probe.returncode == 0, probe.stderr
    found = json.loads(probe.stdout)
    installed = set(found["installed"])
    assert {"springline-engine", "springline-schemas", "numpy", "scipy", "piqp"} <= installed
    assert "osqp" not in installed
    assert not installed & SERVICE_STACK, sorted(installed & SERVICE_STACK)
    assert "springline-service" not in installed
    assert "threadpoolctl" not in installed  # process policy is the service's
    assert "h5py" not in installed  # the `data` extra only
    assert found["via_dual"] > 0
    # the wheel carries the recordings (engine/setup.py): found with no checkout beside it
    data = Path(found["data"])
    assert data.is_relative_to(venv.resolve()) and data.name == "recordings", found["data"]
    for name in ("box2.h5", "jaco_box_pushing.h5", "jaco_box_reaching.h5"):
        assert (data / name).read_bytes() == (REPO / "data" / name).read_bytes()
    # the interior-point kernel: compiled when the wheel was built, inside the environment
    if shutil.which("cc") or shutil.which("gcc"):
        assert found["kernel"] is not None
    if found["kernel"] is not None:
        assert Path(found["kernel"]).resolve().is_relative_to(venv.resolve())


def test_engine_calls_leave_the_garbage_collector_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    from springline import engine
    from springline.engine.examples import via_point_problem

    def refuse() -> None:
        raise AssertionError("the engine touched the garbage collector")

    monkeypatch.setattr(gc, "disable", refuse)
    monkeypatch.setattr(gc, "enable", refuse)
    assert gc.isenabled()
    rep = engine.solve(via_point_problem())
    assert rep.constraints
    assert gc.isenabled()
