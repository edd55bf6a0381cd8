"""Start-up time of the `springline` command, beside the interpreter's own in the same run.

    uv run python bench/cli.py              # 7 rounds
    uv run python bench/cli.py --rounds 15

Every figure is the median wall time of a fresh process (the console script, as a user
runs it): `springline --help`, and `springline solve` on the README's example at 10 nodes
(2-D, start, via point and goal, one sphere at confidence 0.5), beside `python -c pass`,
`python -c "import numpy"` and `python -c "import springline.engine"` (what `solve` cannot
avoid). Rounds run every command in turn, so the machine's slow and fast phases fall on all
rows alike.

Two set-ups:

- `as here`: this environment unchanged (on this machine `PYTHONDONTWRITEBYTECODE=1` over
  a virtual environment that uv installed without compiled bytecode, its default, so every
  start compiles every third-party module it imports from source; the header says which);
- `bytecode`: a warm bytecode cache (`PYTHONPYCACHEPREFIX` in a temporary folder, filled by
  one untimed run of each command): what a machine where Python may write its
  `__pycache__`, or an environment made with `uv sync --compile-bytecode`, sees.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from support.problems import readme_example


def small_problem() -> dict:
    """The README's example at 10 nodes (its via point at node 5)."""
    problem = readme_example()
    problem["nodes"] = 10
    problem["constraints"][1]["node"] = 5
    return problem


TARGETS = {"springline --help": 0.4, "springline solve (10 nodes)": 1.2}


def _springline() -> list[str]:
    script = Path(sys.executable).with_name("springline")
    return [str(script)] if script.exists() else [sys.executable, "-m", "springline.cli"]


def _commands(problem: Path) -> dict[str, list[str]]:
    py = sys.executable
    return {
        "python -c pass": [py, "-c", "pass"],
        'python -c "import numpy"': [py, "-c", "import numpy"],
        'python -c "import springline.engine"': [py, "-c", "import springline.engine"],
        "springline --help": [*_springline(), "--help"],
        "springline solve (10 nodes)": [*_springline(), "solve", str(problem)],
    }


def _run(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    elapsed = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {done.stderr.decode()[-2000:]}")
    return elapsed


def _venv_has_bytecode() -> bool:
    spec = importlib.util.find_spec("numpy")
    if spec is None or spec.origin is None:
        return False
    return Path(importlib.util.cache_from_source(spec.origin)).exists()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=7, help="runs of every command")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="springline-bench-cli-") as tmp:
        problem = Path(tmp) / "problem.json"
        problem.write_text(json.dumps(small_problem()))
        base = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        setups = {
            "as here": dict(os.environ),
            "bytecode": {**base, "PYTHONPYCACHEPREFIX": str(Path(tmp) / "pyc")},
        }
        commands = _commands(problem)
        for cmd in commands.values():  # fills the `bytecode` cache; checks every command
            _run(cmd, setups["bytecode"])
        times: dict[tuple[str, str], list[float]] = {}
        for _ in range(args.rounds):
            for setup, env in setups.items():
                for name, cmd in commands.items():
                    times.setdefault((setup, name), []).append(_run(cmd, env))
    print(
        f"springline start-up, median of {args.rounds} runs (s); "
        f"cores {os.cpu_count()}, load {os.getloadavg()[0]:.2f}"
    )
    flag = os.environ.get("PYTHONDONTWRITEBYTECODE", "")
    compiled = "yes" if _venv_has_bytecode() else "no"
    print(f"this environment: PYTHONDONTWRITEBYTECODE={flag!r}, compiled bytecode: {compiled}")
    width = max(map(len, commands))
    print(f"{'':{width}}  {'as here':>9}  {'bytecode':>9}  {'target':>6}")
    for name in commands:
        med = [statistics.median(times[(s, name)]) for s in setups]
        target = f"{TARGETS[name]:.1f}" if name in TARGETS else ""
        print(f"{name:{width}}  {med[0]:9.3f}  {med[1]:9.3f}  {target:>6}")


if __name__ == "__main__":
    main()
