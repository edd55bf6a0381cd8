"""03: the paper's 2-D obstacle experiment: critical set, exact pruning, confidence levels.

Reads box2.h5 from the repository's data/ (or $SPRINGLINE_DATA).
Run: uv run python examples/03_obstacle_pruning.py
"""

from __future__ import annotations

import sys

from springline import engine
from springline.engine.examples import DataMissing, obstacle_problem
from springline.schemas import FamilyRequest


def main() -> int:
    try:
        paper = obstacle_problem(segment_clearance=False)
    except DataMissing as exc:
        print(exc, file=sys.stderr)
        return 1
    levels = [0.0, 0.1, 0.4, 0.7, 1.0]
    for name, problem in [
        ("nodes only (the paper)", paper),
        ("segments kept clear", obstacle_problem(segment_clearance=True)),
    ]:
        fam = engine.family(FamilyRequest(problem=problem, levels=levels))
        print(f"{name}:")
        for level, rep in zip(levels, fam.reproductions, strict=True):
            print(
                f"  sigma_s = {level:.1f}: p* = {rep.objective:12.4f}  critical "
                f"{len(rep.critical):2d}  pruned {len(rep.pruned):3d}  rounds "
                f"{rep.solver.rounds}  clearance {rep.clearance:.4f}  confidence "
                f"{rep.confidence}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
