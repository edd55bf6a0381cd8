"""01: the paper's 1-D via-point experiment: one solve, every dual, confidence.

Run: uv run python examples/01_via_point.py
"""

from __future__ import annotations

from springline import engine
from springline.engine.examples import via_point_problem


def main() -> None:
    problem = via_point_problem()
    rep = engine.solve(problem)
    print(
        f"p* = {rep.objective:.10g} ({rep.solver.name}, KKT residual {rep.solver.kkt_residual:.1e})"
    )
    for c in rep.constraints:
        kind = "dual" if c.dual_unique else "dual (smallest valid multiplier: r = 0)"
        print(
            f"  {c.id:6s} node {c.node:2d}  {kind} = {c.dual:.6f}  u_upper = {c.u_upper:.6f}"
            f"  confidence = {c.confidence:.3f}"
        )
    print(f"overall confidence: {rep.confidence:.3f}")


if __name__ == "__main__":
    main()
