"""05: the paper's real-world experiment: the Jaco2 box-opening demonstration held in
L1 balls of radius (1 - sigma) 0.05 m in x and y, for sigma = 1, 0.5, 0.

Reads jaco_box_pushing.h5 from the repository's data/ (or $SPRINGLINE_DATA).
Run: uv run python examples/05_jaco_box_confidence.py
"""

from __future__ import annotations

import sys

import numpy as np

from springline import engine
from springline.engine.examples import DataMissing, jaco_box_problem


def main() -> int:
    try:
        problems = [(s, jaco_box_problem(confidence=s)) for s in (1.0, 0.5, 0.0)]
    except DataMissing as exc:
        print(exc, file=sys.stderr)
        return 1
    for sigma, problem in problems:
        rep = engine.solve(problem.model_copy(update={"confidence": False}))
        demo = np.asarray(problem.demonstrations[0].points)
        dev = np.abs(np.asarray(rep.reproduction) - demo)[:, :2].sum(axis=1).max()
        active = sum(c.active and c.dual > 0 for c in rep.constraints)
        print(
            f"sigma = {sigma:.1f}: p* = {rep.objective:.6f}, largest x-y deviation "
            f"{dev * 1000:.1f} mm, {active} constraints shape it"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
