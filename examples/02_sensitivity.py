"""02: perturbation analysis of the via point: p*(u), its dual, the global lower bound.

Run: uv run python examples/02_sensitivity.py
"""

from __future__ import annotations

from springline import engine
from springline.engine.examples import via_point_problem
from springline.schemas import SensitivityRequest


def main() -> None:
    request = SensitivityRequest(
        problem=via_point_problem(), constraint="via", samples=11, reproductions=False
    )
    sweep = engine.sensitivity(request)
    print(
        f"via: p*(0) = {sweep.objective0:.8f}, dual = {sweep.dual0:.6f}, "
        f"u_upper = {sweep.u_upper:.6f} (the paper sets 0.25 by hand)"
    )
    print("      u   p*(u)        dual      lower bound  confidence")
    for s in sweep.samples:
        assert s.objective >= s.lower_bound - 1e-9, "the sensitivity lower bound must hold"
        print(
            f"{s.u:7.4f}  {s.objective:.8f}  {s.dual:8.5f}  {s.lower_bound:.8f}   "
            f"{s.confidence:.3f}"
        )


if __name__ == "__main__":
    main()
