"""Benchmark of the confidence engine against the paper's way of computing the same numbers.

Problems: 3-D, N = 50 ... 5000 nodes; a smooth synthetic demonstration; pinned start and goal;
a via point with a small radius (0.01); one sphere obstacle near the path so that some nodes
press against it (one obstacle constraint per node). For each N, in the same run:

- engine `solve` (duals included; exact pruning), also with `confidence` (u_upper);
- engine 50-sample `sensitivity` sweep of the via point;
- engine 3-level `family` (obstacle confidence 0, 0.5, 1);
- beside each, the baseline of the paper's code: the problem rebuilt in cvxpy for every
  sample with dense I/E/R matrices (as the authors' ElMap_Perturbation_Analysis builds
  them), every constraint present, solved with cvxpy's default solver (OSQP).

Also the paper's 1-D via-point 50-sample sweep (engine vs cvxpy rebuild), and at N = 1000 the
solve with every obstacle constraint present (prune off: 1,001 L1 balls in one QP). Every
engine answer's KKT residual is asserted <= 1e-12. bench/compare.py times two versions of
the engine on these problems side by side. Times are medians of
several repetitions of time.perf_counter; memory (tracemalloc peak, peak RSS) is measured in
a fresh subprocess per N and side.

Usage: uv run python bench/engine.py [--quick] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np

SIZES = [50, 100, 200, 500, 1000, 5000]
QUICK_SIZES = [50, 100, 200, 500]
SAMPLES = 50
LEVELS = [0.0, 0.5, 1.0]
BASELINE_MAX_N = 1000  # dense I/E/R at N = 5000 in 3-D: 4 x (15000^2 x 8 B) = 7.2 GB
RADIUS = 0.08
UNPRUNED_N = 1000  # also solved with every obstacle constraint present (1,001 L1 balls)
KKT_MAX = 1e-12  # every answer's KKT residual


# --------------------------------------------------------------------------- problems


def demo_points(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return np.column_stack([s, 0.3 * np.sin(2 * np.pi * s), 0.2 * np.cos(np.pi * s)])


def sphere_center() -> np.ndarray:
    # Under the first crest of the demonstration: the shortened reproduction presses on it.
    return np.array([0.25, 0.3 - RADIUS - 0.02, 0.2 * np.cos(np.pi * 0.25)])


def via_node(n: int) -> int:
    return (3 * n) // 4


def via_center(demo: np.ndarray, n: int) -> np.ndarray:
    return demo[via_node(n)] + np.array([0.0, -0.05, 0.0])


def stretch_of(n: int) -> float:
    """Stretch weight growing with N so that every N has the same continuum shape."""
    return 0.05 * n


def engine_problem(n: int, *, confidence: bool = False, prune: bool = True):
    from springline.schemas import Demonstration, PointConstraint, Problem, SphereObstacle

    demo = demo_points(n)
    return Problem(
        demonstrations=[Demonstration(points=demo.tolist())],
        stretch=stretch_of(n),
        bend=0.0,
        normalize=True,
        constraints=[
            PointConstraint(id="start", node=0, center=demo[0].tolist()),
            PointConstraint(id="goal", node=-1, center=demo[-1].tolist()),
            PointConstraint(
                id="via", node=via_node(n), center=via_center(demo, n).tolist(), radius=0.01
            ),
        ],
        obstacles=[SphereObstacle(id="ball", center=sphere_center().tolist(), radius=RADIUS)],
        prune=prune,
        segment_clearance=False,
        confidence=confidence,
    )


def paper_1d_problem():
    """The paper's 1-D via-point experiment (springline.engine.examples), timed bare."""
    from springline.engine.examples import via_point_problem

    return via_point_problem().model_copy(update={"segment_clearance": False, "confidence": False})


def paper_1d_demo() -> np.ndarray:
    """Its demonstration (50 samples of the paper's formula)."""
    return np.asarray(paper_1d_problem().demonstrations[0].points, dtype=float).ravel()


def sphere_l1_distance(c: np.ndarray, radius: float, p: np.ndarray) -> float:
    """L1 distance from p to the Euclidean ball: sum max(|v| - t, 0), ||clip(v, t)|| = radius."""
    v = np.abs(p - c)
    if np.linalg.norm(v) <= radius:
        return 0.0
    lo, hi = 0.0, float(v.max())
    for _ in range(100):
        t = 0.5 * (lo + hi)
        lo, hi = (t, hi) if np.linalg.norm(np.minimum(v, t)) < radius else (lo, t)
    return float(np.sum(np.maximum(v - 0.5 * (lo + hi), 0.0)))


# --------------------------------------------------------------------------- the baseline


class PaperBaseline:
    """The paper's way: dense stacked I/E/R, cvxpy rebuilt per sample, default solver."""

    def __init__(self, demo: np.ndarray, stretch: float, bend: float, gamma: float) -> None:
        self.demo = demo
        self.n, self.d = demo.shape
        self.stretch, self.bend, self.gamma = stretch, bend, gamma
        self.solver = ""

    def build(self):
        import cvxpy as cp

        n, d = self.n, self.d
        m = n * d
        eye = np.eye(m)
        e = np.zeros((m - 1, m))
        e[:, :-1] -= np.eye(m - 1)
        e[:, 1:] += np.eye(m - 1)
        r = np.zeros((m - 2, m))
        r[:, :-2] += np.eye(m - 2)
        r[:, 1:-1] -= 2 * np.eye(m - 2)
        r[:, 2:] += np.eye(m - 2)
        for k in range(1, d):  # no difference couples one dimension to the next
            e[k * n - 1, :] = 0.0
            r[k * n - 2, :] = 0.0
            r[k * n - 1, :] = 0.0
        x = cp.Variable(m)
        stacked = self.demo.T.ravel()  # dimension-major, as the authors stack x, y, z
        obj = (
            self.gamma * cp.sum_squares(eye @ x - eye @ stacked)
            + self.stretch * cp.sum_squares(e @ x)
            + self.bend * cp.sum_squares(r @ x)
        )
        return x, obj

    def node(self, x, j: int, dims: list[int] | None = None):
        dims = list(range(self.d)) if dims is None else dims
        import cvxpy as cp

        return cp.hstack([x[k * self.n + j] for k in dims])

    def solve(self, point: list[tuple[int, np.ndarray, float]], balls: list[tuple]) -> dict:
        """point: (node, centre, r + u); balls: (node, anchor, radius + u). Rebuilt every call."""
        import cvxpy as cp

        x, obj = self.build()
        cons = [cp.norm1(self.node(x, j) - y) <= rhs for j, y, rhs in point]
        cons += [cp.norm1(self.node(x, j) - a) <= rhs for j, a, rhs in balls]
        prob = cp.Problem(cp.Minimize(obj), cons)
        prob.solve()
        self.solver = prob.solver_stats.solver_name if prob.solver_stats else "?"
        return {
            "objective": float(prob.value),
            "duals": [float(np.atleast_1d(c.dual_value)[0]) for c in cons],
            "x": np.asarray(x.value).reshape(self.d, self.n).T,
        }


def baseline_for(n: int) -> tuple[PaperBaseline, list, list]:
    demo = demo_points(n)
    base = PaperBaseline(demo, stretch_of(n), 0.0, 1.0 / n)
    point = [
        (0, demo[0], 0.0),
        (n - 1, demo[-1], 0.0),
        (via_node(n), via_center(demo, n), 0.01),
    ]
    c = sphere_center()
    radii = [sphere_l1_distance(c, RADIUS, demo[j]) for j in range(n)]
    balls = [(j, demo[j], radii[j]) for j in range(n)]
    return base, point, balls


def baseline_sweep_sample(base, point, balls, u: float, via: int = 2) -> float:
    """One sample of the sweep: the via constraint (index `via`) loosened by u, all rebuilt."""
    p = list(point)
    j, y, rhs = p[via]
    p[via] = (j, y, rhs + u)
    return base.solve(p, balls)["objective"]


def baseline_family(base, point, balls, levels: list[float]) -> list[float]:
    """Critical set from one solve, then one rebuild per level, all constraints present."""
    first = base.solve(point, balls)
    obs = first["duals"][len(point) :]
    thr = 1e-6 * max(1.0, max(obs))
    out = []
    for s in levels:
        tight = [
            (j, a, r * (1 - s) if lam > thr else r)
            for (j, a, r), lam in zip(balls, obs, strict=True)
        ]
        out.append(base.solve(point, tight)["objective"])
    return out


# --------------------------------------------------------------------------- timing


def median_time(fn: Callable[[], Any], reps: int, warmup: int = 1) -> tuple[float, Any]:
    out = None
    for _ in range(warmup):
        out = fn()
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def cold(fn: Callable[[], Any]) -> Callable[[], Any]:
    """`fn` with the engine's objective cache emptied first: every timed call assembles its
    problem from scratch, as the baseline does."""
    from springline.engine import objective

    def run() -> Any:
        objective.clear_cache()
        return fn()

    return run


def run_engine(n: int, reps: int) -> dict:
    from springline.engine import family, sensitivity, solve
    from springline.schemas import FamilyRequest, SensitivityRequest

    problem = engine_problem(n)
    t_solve, rep = median_time(cold(lambda: solve(problem)), reps)
    t_warm, _ = median_time(lambda: solve(problem), reps)
    conf = engine_problem(n, confidence=True)
    t_conf, _ = median_time(cold(lambda: solve(conf)), reps)
    req = SensitivityRequest(problem=problem, constraint="via", samples=SAMPLES)
    t_sweep, sweep = median_time(cold(lambda: sensitivity(req)), reps)
    freq = FamilyRequest(problem=problem, levels=LEVELS)
    t_fam, fam = median_time(cold(lambda: family(freq)), reps)
    via = next(c for c in rep.constraints if c.id == "via")
    extra: dict[str, Any] = {}
    if n == UNPRUNED_N:  # every obstacle constraint present at once (1,001 L1 balls)
        full = engine_problem(n, prune=False)
        extra["solve_unpruned_s"], every = median_time(cold(lambda: solve(full)), reps)
        assert every.solver.kkt_residual <= KKT_MAX, every.solver.kkt_residual
    for answer in [rep, *fam.reproductions]:
        assert answer.solver.kkt_residual <= KKT_MAX, answer.solver.kkt_residual
    return {
        **extra,
        "solve_s": t_solve,
        "solve_cached_objective_s": t_warm,
        "solve_confidence_s": t_conf,
        "sweep_s": t_sweep,
        "family_s": t_fam,
        "objective": rep.objective,
        "via_dual": via.dual,
        "critical": len(rep.critical),
        "pruned": len(rep.pruned),
        "rounds": rep.solver.rounds,
        "solver": rep.solver.name,
        "u_upper": sweep.u_upper,
        "family_objectives": [r.objective for r in fam.reproductions],
    }


def run_baseline(n: int, reps: int, sweep_samples: int) -> dict:
    base, point, balls = baseline_for(n)
    t_solve, out = median_time(lambda: base.solve(point, balls), reps, warmup=0)
    us = np.linspace(-0.01, 0.25, SAMPLES)
    measured = us if sweep_samples >= SAMPLES else us[:: math.ceil(SAMPLES / sweep_samples)]
    t = time.perf_counter()
    for u in measured:
        baseline_sweep_sample(base, point, balls, float(u))
    per_sample = (time.perf_counter() - t) / len(measured)
    t = time.perf_counter()
    fam = baseline_family(base, point, balls, LEVELS)
    t_fam = time.perf_counter() - t
    return {
        "solve_s": t_solve,
        "sweep_s": per_sample * SAMPLES,
        "sweep_samples_measured": len(measured),
        "family_s": t_fam,
        "objective": out["objective"],
        "via_dual": out["duals"][2],
        "solver": base.solver,
        "family_objectives": fam,
    }


def run_1d(reps: int, baseline_reps: int) -> dict:
    from springline.engine import sensitivity
    from springline.schemas import SensitivityRequest

    problem = paper_1d_problem()
    req = SensitivityRequest(problem=problem, constraint="via", u_min=0.0, u_max=0.25,
                             samples=SAMPLES)  # fmt: skip
    t_engine, sweep = median_time(cold(lambda: sensitivity(req)), reps)
    x = paper_1d_demo().reshape(-1, 1)
    base = PaperBaseline(x, 8.0, 8.0, 1.0)
    point = [(0, x[0], 0.0), (22, x[22], 0.01), (49, x[49], 0.0)]

    def baseline_sweep():
        us = np.linspace(0.0, 0.25, SAMPLES)
        return [baseline_sweep_sample(base, point, [], float(u), via=1) for u in us]

    t_base, vals = median_time(baseline_sweep, baseline_reps, warmup=1 if baseline_reps > 1 else 0)
    eng = [s.objective for s in sweep.samples]
    return {
        "engine_s": t_engine,
        "baseline_s": t_base,
        "ratio": t_base / t_engine,
        "baseline_solver": base.solver,
        "u_upper": sweep.u_upper,
        "max_rel_objective_diff": float(
            max(abs(a - b) / abs(b) for a, b in zip(eng, vals, strict=True))
        ),
    }


# --------------------------------------------------------------------------- memory


def memory_probe(side: str, n: int, trace: bool) -> dict:
    """Run in a fresh interpreter: peak tracemalloc (`trace`) or peak RSS (not `trace`:
    tracemalloc's own bookkeeping would inflate it) of one solve + sweep + family (side
    "engine"), of one solve only ("engine-solve"), or of one baseline solve."""
    if side.startswith("engine"):
        from springline.engine import family, sensitivity, solve
        from springline.schemas import FamilyRequest, SensitivityRequest

        problem = engine_problem(n)
        solve(engine_problem(20))  # load everything lazily imported
    else:
        import cvxpy  # noqa: F401

    rss0 = peak_rss_mb()
    if trace:
        tracemalloc.start()
    if side == "engine-solve":
        solve(problem)
    elif side == "engine":
        solve(problem)
        sensitivity(SensitivityRequest(problem=problem, constraint="via", samples=SAMPLES))
        family(FamilyRequest(problem=problem, levels=LEVELS))
    else:
        base, point, balls = baseline_for(n)
        base.solve(point, balls)
    if trace:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return {"tracemalloc_peak_mb": peak / 2**20}
    return {"rss_peak_mb": peak_rss_mb(), "rss_before_mb": rss0}


def peak_rss_mb() -> float:
    """Peak RSS of this process image (VmHWM; ru_maxrss would carry the parent's over exec)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def measure_memory(side: str, n: int) -> dict | None:
    """Peak tracemalloc and peak RSS of `side` at N = n, each from its own fresh process."""
    merged: dict = {}
    for how in ("trace", "rss"):
        cmd = [sys.executable, __file__, "--memory-probe", side, str(n), how]
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, check=True)
        except (subprocess.SubprocessError, OSError) as exc:
            return {"error": str(exc)[:200]}
        merged.update(json.loads(out.stdout.strip().splitlines()[-1]))
    return merged


# --------------------------------------------------------------------------- report


def exponent(n0: int, v0: float | None, n1: int, v1: float | None) -> float | None:
    if not v0 or not v1 or v0 <= 0 or v1 <= 0:
        return None
    return math.log(v1 / v0) / math.log(n1 / n0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="N up to 500, fewer repetitions")
    ap.add_argument("--json", help="write the figures as JSON to this path")
    ap.add_argument("--no-memory", action="store_true", help="skip the memory subprocesses")
    ap.add_argument("--memory-probe", nargs=3, metavar=("SIDE", "N", "HOW"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.memory_probe:
        side, n, how = args.memory_probe
        print(json.dumps(memory_probe(side, int(n), how == "trace")))
        return 0

    from rich.console import Console
    from rich.table import Table

    console = Console(width=max(160, Console().width))
    sizes = QUICK_SIZES if args.quick else SIZES
    reps = 3 if args.quick else 7
    results: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
        "quick": args.quick,
        "samples": SAMPLES,
        "levels": LEVELS,
        "sizes": {},
    }
    console.print("[bold]paper 1-D via-point sweep (50 samples)[/bold] ...")
    results["paper_1d_sweep"] = run_1d(reps=15 if not args.quick else 5,
                                       baseline_reps=3 if not args.quick else 1)  # fmt: skip
    for n in sizes:
        console.print(f"N = {n}: engine ...")
        row: dict[str, Any] = {"engine": run_engine(n, reps if n < 5000 else 3)}
        if n <= BASELINE_MAX_N:
            console.print(f"N = {n}: baseline (cvxpy rebuild per sample) ...")
            b_reps = (3 if n <= 200 else 1) if not args.quick else 1
            sweep_samples = SAMPLES if n <= (100 if not args.quick else 50) else 5
            row["baseline"] = run_baseline(n, b_reps, sweep_samples)
        else:
            m = 3 * n
            row["baseline"] = {
                "skipped": f"dense I/E/R need {4 * m * m * 8 / 2**30:.1f} GiB at N = {n}"
            }
        if not args.no_memory:
            console.print(f"N = {n}: memory ...")
            row["engine"]["memory"] = measure_memory("engine", n)
            row["engine"]["memory_solve"] = measure_memory("engine-solve", n)
            if "skipped" not in row["baseline"]:
                row["baseline"]["memory"] = measure_memory("baseline", n)
        results["sizes"][str(n)] = row

    # Table.
    t = Table(title="Springline engine vs the paper's cvxpy rebuild (3-D, one ball per node)")
    columns = ["N", "crit", "solve ms", "base ms", "x", "+conf ms", "sweep ms", "base ms", "x"]
    columns += ["family ms", "base ms", "x", "eng MB", "RSS all", "RSS solve", "base MB", "Δobj"]
    for col in columns:
        t.add_column(col, justify="right")
    for n in sizes:
        row = results["sizes"][str(n)]
        e, b = row["engine"], row["baseline"]
        mem = e.get("memory") or {}
        bmem = b.get("memory") or {}

        def ms(v):
            return f"{v * 1e3:.1f}" if isinstance(v, float) else "-"

        def ratio(key, b=b, e=e):
            return f"{b[key] / e[key]:.0f}" if key in b else "-"

        note = "" if b.get("sweep_samples_measured", SAMPLES) == SAMPLES else "*"
        dobj = (
            f"{abs(e['objective'] - b['objective']) / abs(e['objective']):.1e}"
            if "objective" in b
            else "-"
        )
        t.add_row(
            str(n), str(e["critical"]), ms(e["solve_s"]), ms(b.get("solve_s")), ratio("solve_s"),
            ms(e["solve_confidence_s"]), ms(e["sweep_s"]), ms(b.get("sweep_s")) + note,
            ratio("sweep_s"), ms(e["family_s"]), ms(b.get("family_s")), ratio("family_s"),
            f"{mem.get('tracemalloc_peak_mb', float('nan')):.1f}",
            f"{mem.get('rss_peak_mb', float('nan')):.0f}",
            f"{(e.get('memory_solve') or {}).get('rss_peak_mb', float('nan')):.0f}",
            f"{bmem.get('tracemalloc_peak_mb', float('nan')):.0f}" if bmem else "-", dobj,
        )  # fmt: skip
    console.print(t)
    console.print(
        "times: median of repetitions (time.perf_counter); x = baseline / engine; crit = critical "
        "obstacle constraints; eng MB = tracemalloc peak of solve + sweep + family; RSS all / RSS "
        "solve = peak RSS (MB, fresh process, interpreter included) of those / of one solve; "
        "base MB = tracemalloc peak of one baseline solve; Δobj = relative objective difference "
        "engine vs baseline (cvxpy default OSQP tolerances). Every engine time is cold: the "
        "objective cache is emptied before each call."
    )
    for n, r in results["sizes"].items():
        if "solve_unpruned_s" in r["engine"]:
            console.print(f"N={n}, every obstacle constraint present (prune off): "
                          f"{r['engine']['solve_unpruned_s'] * 1e3:.1f} ms")  # fmt: skip
    cached = [
        f"N={n}: {r['engine']['solve_cached_objective_s'] * 1e3:.1f} ms"
        for n, r in results["sizes"].items()
        if "solve_cached_objective_s" in r["engine"]
    ]
    if cached:
        console.print("solve with the objective cached (same demonstrations): " + ", ".join(cached))
    one = results["paper_1d_sweep"]
    console.print(
        f"paper 1-D sweep, 50 samples: engine {one['engine_s'] * 1e3:.2f} ms, cvxpy rebuild "
        f"({one['baseline_solver']}) {one['baseline_s'] * 1e3:.0f} ms: {one['ratio']:.0f}x; "
        f"max rel. objective difference {one['max_rel_objective_diff']:.1e}"
    )
    console.print(
        "* baseline sweep: per-sample time measured on "
        + ", ".join(
            f"N={n}: {results['sizes'][str(n)]['baseline'].get('sweep_samples_measured')}"
            for n in sizes
            if "sweep_samples_measured" in results["sizes"][str(n)]["baseline"]
        )
        + f" of {SAMPLES} samples, times {SAMPLES} (every sample is a full rebuild)."
    )
    for n in sizes:
        b = results["sizes"][str(n)]["baseline"]
        if "skipped" in b:
            console.print(f"baseline at N = {n} skipped: {b['skipped']}")

    # Growth exponents.
    n0, n1 = (500, 5000) if 5000 in sizes else (sizes[-2], sizes[-1])
    e0, e1 = results["sizes"][str(n0)]["engine"], results["sizes"][str(n1)]["engine"]
    growth = {}
    for key in ("solve_s", "solve_confidence_s", "sweep_s", "family_s"):
        growth[key] = exponent(n0, e0[key], n1, e1[key])
    m0, m1 = e0.get("memory") or {}, e1.get("memory") or {}
    growth["tracemalloc_peak"] = exponent(
        n0, m0.get("tracemalloc_peak_mb"), n1, m1.get("tracemalloc_peak_mb")
    )
    if m0 and m1 and "rss_peak_mb" in m0 and "rss_peak_mb" in m1:
        growth["rss_increment"] = exponent(
            n0, m0["rss_peak_mb"] - m0["rss_before_mb"], n1, m1["rss_peak_mb"] - m1["rss_before_mb"]
        )
    results["growth"] = {"between": [n0, n1], **growth}
    console.print(
        f"growth exponent in N between {n0} and {n1}: "
        + ", ".join(f"{k} {v:.2f}" for k, v in growth.items() if v is not None)
    )

    # Targets (issue 2).
    targets = []
    targets.append(("1-D sweep >= 100x baseline", one["ratio"] >= 100, f"{one['ratio']:.0f}x"))
    targets.append(
        ("1-D sweep <= 3 ms", one["engine_s"] <= 3e-3, f"{one['engine_s'] * 1e3:.2f} ms")
    )
    if "1000" in results["sizes"]:
        r = results["sizes"]["1000"]
        ratio = r["baseline"]["solve_s"] / r["engine"]["solve_s"]
        targets.append(("N=1000 solve >= 100x baseline", ratio >= 100, f"{ratio:.0f}x"))
        targets.append(("N=1000 solve <= 20 ms", r["engine"]["solve_s"] <= 0.02,
                        f"{r['engine']['solve_s'] * 1e3:.1f} ms"))  # fmt: skip
        full = r["engine"].get("solve_unpruned_s")
        if full is not None:
            targets.append(("N=1000 solve, every ball present, <= 20 ms", full <= 0.02,
                            f"{full * 1e3:.1f} ms"))  # fmt: skip
    if 5000 in sizes:
        for key in ("solve_s", "sweep_s", "family_s", "tracemalloc_peak", "rss_increment"):
            v = growth.get(key)
            targets.append((f"exponent {key} <= 1.2", v is not None and v <= 1.2,
                            "-" if v is None else f"{v:.2f}"))  # fmt: skip
        for key, what in (("memory_solve", "solve"), ("memory", "solve + sweep + family")):
            mem = results["sizes"]["5000"]["engine"].get(key) or {}
            if "rss_peak_mb" in mem:
                targets.append((f"N=5000 peak RSS <= 300 MB ({what})", mem["rss_peak_mb"] <= 300,
                                f"{mem['rss_peak_mb']:.0f} MB"))  # fmt: skip
    results["targets"] = [{"target": a, "met": b, "value": c} for a, b, c in targets]
    for a, b, c in targets:
        console.print(f"  [{'green' if b else 'red'}]{'met' if b else 'MISSED'}[/] {a}: {c}")

    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
        console.print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
