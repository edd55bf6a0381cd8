"""`springline quickstart`: the paper's 1-D via-point example, solved and analysed."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from rich.table import Table


def main(output: Path) -> None:
    """Solve, sweep the via point, print the figures, write JSON and a PNG to `output`."""
    from springline import engine
    from springline.cli.plotting import plot
    from springline.engine.examples import via_point_problem
    from springline.schemas import SensitivityRequest

    console = Console()
    problem = via_point_problem()
    rep = engine.solve(problem)
    sweep = engine.sensitivity(SensitivityRequest(problem=problem, constraint="via", samples=50))
    output.mkdir(parents=True, exist_ok=True)
    (output / "problem.json").write_text(problem.model_dump_json(indent=2))
    (output / "reproduction.json").write_text(rep.model_dump_json(indent=2, exclude_none=True))
    (output / "sensitivity.json").write_text(sweep.model_dump_json(indent=2, exclude_none=True))
    png = plot(problem, [(0.0, rep)], sweep, output / "via_point.png")

    console.print(
        "[bold]Springline quickstart[/bold]: the paper's 1-D via-point experiment "
        "(50 nodes, stretch = bend = 8)"
    )
    console.print(
        f"optimal objective p* = {rep.objective:.10g}   "
        f"solver {rep.solver.name}, KKT residual {rep.solver.kkt_residual:.1e}"
    )
    table = Table("constraint", "node", "dual", "unique", "active", "u_upper", "confidence")
    for c in rep.constraints:
        table.add_row(
            c.id,
            str(c.node),
            f"{c.dual:.6g}",
            "yes" if c.dual_unique else "bound",
            "yes" if c.active else "no",
            "" if c.u_upper is None else f"{c.u_upper:.6g}",
            "" if c.confidence is None else f"{c.confidence:.3f}",
        )
    console.print(table)
    worst = min(s.objective - s.lower_bound for s in sweep.samples)
    console.print(
        f"sweep of 'via': {len(sweep.samples)} samples, u in "
        f"[{sweep.samples[0].u:.3g}, {sweep.samples[-1].u:.3g}], u_upper = "
        f"{sweep.u_upper:.6g}; min(p*(u) - lower bound) = {worst:.2e} (>= 0)"
    )
    console.print(f"overall confidence {rep.confidence:.3f}; wrote {output}/*.json and {png}")
