"""Service start-up: how long `springline serve` takes to answer HTTP and to say ready, and
what the first zenoh query after ready costs, beside baselines measured in the same run.

    uv run python bench/startup.py               # 3 rounds, workers: every core
    uv run python bench/startup.py --rounds 5 --workers 1
    uv run python bench/startup.py --bytecode    # with a warm bytecode cache (see below)

Each round starts `springline serve` (the console script, as an operator runs it) on free
loopback ports with a fresh SQLite store, polls `/readyz` every 10 ms, and as soon as it
says ready opens a zenoh session to the service and sends a small reproduce (3-D, N = 30),
then the same query again. Printed per round, then as medians:

- `http`: seconds from the start until HTTP answers at all; `ready`: until `/readyz` is 200;
- `zenoh first`: the first query's wall time minus its own solve time (the `solver` timings
  in its answer), i.e. what a query pays for coming first; `zenoh again`: the same for the
  second query, the baseline;
- `front cpu` and `solver cpu`: CPU seconds (user + system, from /proc) that the service
  process and its fork server with the workers had spent when it said ready: what the start
  costs whatever the machine's load (on 2 idle cores the two run side by side, so ready
  comes after about the larger of them);
- `import engine`: `python -c "import springline.engine"` in the same round, the least a
  solver process costs before it can answer (the ratio `ready / import engine` says how
  much more than that the service needs).

Where `PYTHONDONTWRITEBYTECODE` is set over an environment installed without compiled
bytecode (this machine), every process compiles every module it imports from source, which
is most of the front end's start; `--bytecode` runs with a warm cache instead
(`PYTHONPYCACHEPREFIX` in a temporary folder, filled by one untimed round), as an environment
made with `uv sync --compile-bytecode` (or the Docker image) starts.

Targets (issue 15): ready <= 3 s on this machine, the first zenoh query after ready <= 100
ms plus its solve.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "service"))
from service_support import free_port, sample_problem

TARGETS = {"ready_s": 3.0, "zenoh_first_overhead_ms": 100.0}


def _springline() -> list[str]:
    script = Path(sys.executable).with_name("springline")
    return [str(script)] if script.exists() else [sys.executable, "-m", "springline.cli"]


def _import_engine(env: dict[str, str]) -> float:
    started = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import springline.engine"], check=True, env=env)
    return time.perf_counter() - started


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of one process (Linux /proc), 0 when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _children(pid: int) -> list[int]:
    """Every descendant of a process (Linux /proc)."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids = [int(k) for k in (task / "children").read_text().split()]
        except OSError:
            continue
        for kid in kids:
            out += [kid, *_children(kid)]
    return out


def _solve_ms(result: Any) -> float:
    solver = result.solver
    return float(getattr(solver, "setup_ms", 0.0) or 0.0) + float(solver.solve_ms or 0.0)


def one_round(workers: int | None, env_extra: dict[str, str]) -> dict[str, float]:
    """Start a service, time its readiness and its first zenoh queries, stop it."""
    import springline.client as sdk

    port, zport = free_port(), free_port()
    folder = Path(tempfile.mkdtemp(prefix="springline-startup-"))
    args = [*_springline(), "serve", "--port", str(port), "--listen", f"tcp/127.0.0.1:{zport}",
            "--store", f"sqlite:///{folder / 'store.db'}", "--log-level", "warning"]  # fmt: skip
    if workers is not None:
        args += ["--workers", str(workers)]
    env = {k: v for k, v in os.environ.items() if not k.startswith("SPRINGLINE_")}
    env.update(env_extra)
    problem = sample_problem(30)
    started = time.perf_counter()
    proc = subprocess.Popen(args, env=env)
    http_at = ready_at = None
    try:
        with httpx.Client(timeout=1.0) as http:
            while ready_at is None:
                if proc.poll() is not None:
                    raise RuntimeError(f"springline serve exited with {proc.returncode}")
                try:
                    status = http.get(f"http://127.0.0.1:{port}/readyz").status_code
                except httpx.HTTPError:
                    status = None
                now = time.perf_counter() - started
                if status is not None and http_at is None:
                    http_at = now
                if status == 200:
                    ready_at = now
                    front_cpu = _cpu_s(proc.pid)
                    solver_cpu = sum(_cpu_s(kid) for kid in _children(proc.pid))
                else:
                    time.sleep(0.01)
        t = time.perf_counter()
        with sdk.ZenohClient([f"tcp/127.0.0.1:{zport}"], wait=10.0) as z:
            session_s = time.perf_counter() - t
            laps = []
            for _ in range(2):
                t = time.perf_counter()
                result = z.reproduce(problem)
                laps.append(1e3 * (time.perf_counter() - t) - _solve_ms(result))
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(folder, ignore_errors=True)
    assert http_at is not None
    return {
        "http_s": http_at,
        "ready_s": ready_at,
        "front_cpu_s": front_cpu,
        "solver_cpu_s": solver_cpu,
        "zenoh_session_s": session_s,
        "zenoh_first_overhead_ms": laps[0],
        "zenoh_again_overhead_ms": laps[1],
        "import_engine_s": _import_engine(env),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=None, help="default: every core")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    parser.add_argument(
        "--bytecode", action="store_true", help="with a warm bytecode cache (see the docstring)"
    )
    opts = parser.parse_args()
    env_extra: dict[str, str] = {}
    cache = None
    if opts.bytecode:
        cache = tempfile.mkdtemp(prefix="springline-pyc-")
        env_extra = {"PYTHONPYCACHEPREFIX": cache, "PYTHONDONTWRITEBYTECODE": ""}
        one_round(opts.workers, env_extra)  # untimed: fills the cache
    load = os.getloadavg()[0]
    print(f"springline serve start-up, {opts.rounds} rounds; cores {os.cpu_count()}, "
          f"load {load:.2f}, workers {opts.workers or 'every core'}, "
          f"bytecode {'warm cache' if opts.bytecode else 'as here'}")  # fmt: skip
    rounds = []
    for r in range(opts.rounds):
        figures = one_round(opts.workers, env_extra)
        rounds.append(figures)
        print(f"round {r + 1}: " + ", ".join(f"{k} {v:.3f}" for k, v in figures.items()))
    median = {k: statistics.median(f[k] for f in rounds) for k in rounds[0]}
    print()
    print(f"{'':34}{'median':>10}{'target':>10}")
    for key, value in median.items():
        target = TARGETS.get(key)
        print(f"{key:34}{value:10.3f}{'' if target is None else f'{target:10.3f}'}")
    print(f"ready / import engine: {median['ready_s'] / median['import_engine_s']:.2f}")
    first, again = median["zenoh_first_overhead_ms"], median["zenoh_again_overhead_ms"]
    print(f"first zenoh query over the next one (ms past the solve): {first:.1f} vs {again:.1f}")
    if opts.json:
        opts.json.write_text(json.dumps({"rounds": rounds, "median": median}, indent=2))
    if cache is not None:
        shutil.rmtree(cache, ignore_errors=True)


if __name__ == "__main__":
    main()
