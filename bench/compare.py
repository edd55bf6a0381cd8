"""Two versions of the engine side by side on every problem of bench/engine.py.

Each version runs in a worker process of its own worktree's environment (its own
`springline.engine`); the problems are built once by this file's bench/engine.py in both,
and the rounds are interleaved (every round runs every problem once in each version, the
order of the versions alternating), so both see the same machine load. Every QP answer
either engine hands out is checked: its KKT residual is recorded, and this version's must
be <= 1e-12. Prints medians per problem and the ratio new / old.

With --piqp the new side runs with its structured interior point off (`QP.structured`),
every cold start from PIQP: `--base .` then compares PIQP with the compiled kernel in one
version.

Usage: uv run python bench/compare.py --base /work/wt-qp-base [--rounds 15] [--quick]
       [--piqp] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
KKT_MAX = 1e-12


# ----------------------------------------------------------------------------- worker


def cases(quick: bool) -> dict[str, Any]:
    """Every problem of bench/engine.py as a callable (objective cache emptied first,
    except where the problem is the cached solve)."""
    sys.path.insert(0, str(HERE))
    import engine as be  # bench/engine.py
    from springline.engine import family, objective, sensitivity, solve
    from springline.schemas import FamilyRequest, SensitivityRequest

    def cold(fn):
        def run():
            objective.clear_cache()
            return fn()

        return run

    out: dict[str, Any] = {}
    one = SensitivityRequest(
        problem=be.paper_1d_problem(), constraint="via", u_min=0.0, u_max=0.25,
        samples=be.SAMPLES,
    )  # fmt: skip
    out["1-D paper sweep (50)"] = cold(lambda: sensitivity(one))
    for n in be.QUICK_SIZES if quick else be.SIZES:
        p = be.engine_problem(n)
        conf = be.engine_problem(n, confidence=True)
        req = SensitivityRequest(problem=p, constraint="via", samples=be.SAMPLES)
        freq = FamilyRequest(problem=p, levels=be.LEVELS)
        out[f"N={n} solve"] = cold(lambda p=p: solve(p))
        out[f"N={n} solve (objective cached)"] = lambda p=p: solve(p)
        out[f"N={n} solve + confidence"] = cold(lambda p=conf: solve(p))
        out[f"N={n} sweep (50)"] = cold(lambda r=req: sensitivity(r))
        out[f"N={n} family (3)"] = cold(lambda r=freq: family(r))
        if n == be.UNPRUNED_N:
            full = be.engine_problem(n, prune=False)
            out[f"N={n} solve, every ball present"] = cold(lambda p=full: solve(p))
    return out


def worker(quick: bool, piqp: bool = False) -> None:
    """Answer `run NAME` lines with the time and the largest KKT residual of that run."""
    from springline.engine.qp import QP

    if piqp:
        QP.structured = False  # every cold start from PIQP

    worst = [0.0]
    solve0, without0 = QP.solve, QP.solve_without

    def note(res):
        if res is not None and res.status == "optimal":
            worst[0] = max(worst[0], float(res.kkt))
        return res

    QP.solve = lambda self, *a, **k: note(solve0(self, *a, **k))  # type: ignore[method-assign]
    QP.solve_without = lambda self, *a, **k: note(without0(self, *a, **k))  # type: ignore
    table = cases(quick)
    print(json.dumps(list(table)), flush=True)
    for line in sys.stdin:
        name = line.strip()
        if not name:
            continue
        worst[0] = 0.0
        t = time.perf_counter()
        table[name]()
        dt = time.perf_counter() - t
        print(json.dumps({"s": dt, "kkt": worst[0]}), flush=True)


# ----------------------------------------------------------------------------- driver


class Side:
    """One version's worker process."""

    def __init__(self, label: str, root: Path, quick: bool, piqp: bool = False) -> None:
        self.label = label
        cmd = ["uv", "run", "--quiet", "--frozen", "python", str(Path(__file__)), "--worker"]
        if quick:
            cmd.append("--quick")
        if piqp:
            cmd.append("--piqp")
        self.proc = subprocess.Popen(
            cmd, cwd=root, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        assert self.proc.stdout is not None
        self.names = json.loads(self.proc.stdout.readline())

    def run(self, name: str) -> dict:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(name + "\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", help="worktree of the previous version (required)")
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--quick", action="store_true", help="N up to 500")
    ap.add_argument("--json", help="write the figures as JSON here")
    ap.add_argument("--piqp", action="store_true", help="new side: every cold start from PIQP")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.quick, args.piqp)
        return 0
    if not args.base:
        ap.error("--base is required")
    new = Side("new", HERE.parent, args.quick, args.piqp)
    old = Side("old", Path(args.base).resolve(), args.quick)
    names = new.names
    times: dict[str, dict[str, list[float]]] = {n: {"new": [], "old": []} for n in names}
    kkt: dict[str, dict[str, float]] = {n: {"new": 0.0, "old": 0.0} for n in names}
    for side in (new, old):  # warm-up: imports, first factorizations
        for name in names:
            side.run(name)
    for r in range(args.rounds):
        for name in names:
            # the big problems fewer times: their medians settle sooner
            if "5000" in name and r >= max(3, args.rounds // 3):
                continue
            for side in (new, old) if r % 2 == 0 else (old, new):
                got = side.run(name)
                times[name][side.label].append(got["s"])
                kkt[name][side.label] = max(kkt[name][side.label], got["kkt"])
    new.close()
    old.close()
    rows = []
    print(f"{'problem':40s} {'old ms':>9s} {'new ms':>9s} {'new/old':>8s} {'kkt old':>9s} "
          f"{'kkt new':>9s}")  # fmt: skip
    for name in names:
        o = statistics.median(times[name]["old"]) * 1e3
        nw = statistics.median(times[name]["new"]) * 1e3
        rows.append({"problem": name, "old_ms": o, "new_ms": nw, "ratio": nw / o,
                     "kkt_old": kkt[name]["old"], "kkt_new": kkt[name]["new"],
                     "rounds": len(times[name]["new"])})  # fmt: skip
        print(f"{name:40s} {o:9.2f} {nw:9.2f} {nw / o:8.2f} {kkt[name]['old']:9.1e} "
              f"{kkt[name]['new']:9.1e}")  # fmt: skip
    print("medians of interleaved rounds (time.perf_counter, cold objective cache unless said);"
          " kkt: largest KKT residual of any QP answer of that problem")  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    bad = [r["problem"] for r in rows if not r["kkt_new"] <= KKT_MAX]
    assert not bad, f"KKT residual above {KKT_MAX:g} on {bad}"
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
