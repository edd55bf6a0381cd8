"""Render a request's results as one PNG: the paths (demonstration, reproductions with
confidence as opacity, constraints, obstacles) and the perturbation curve p*(u)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from springline.schemas import (
    BoxObstacle,
    FamilyRequest,
    Problem,
    Reproduction,
    SensitivityRequest,
    SensitivityResult,
)


class LevelsError(ValueError):
    """`--levels` is not a comma-separated list of numbers."""


def render_request(
    payload: bytes, output: Path, *, constraint: str | None = None, levels: str = ""
) -> Path:
    """Solve what the payload asks (Problem, SensitivityRequest or FamilyRequest), plot it."""
    from springline import engine

    data = json.loads(payload)
    if isinstance(data, dict) and "problem" in data and "constraint" in data:
        req = SensitivityRequest.model_validate(data)
        problem, sweep = req.problem, engine.sensitivity(req)
    else:
        problem = (
            FamilyRequest.model_validate(data).problem
            if isinstance(data, dict) and "levels" in data
            else Problem.model_validate(data)
        )
        sweep = None
    if isinstance(data, dict) and "levels" in data:
        lv = FamilyRequest.model_validate(data).levels
    elif levels:
        try:
            lv = [float(v) for v in levels.split(",")]
        except ValueError:
            raise LevelsError(
                f"--levels takes numbers separated by commas, got {levels!r}"
            ) from None
    else:
        lv = [problem.obstacle_confidence]
    fam = engine.family(FamilyRequest(problem=problem, levels=lv))
    base = fam.reproductions[0]
    if sweep is None:
        target = constraint or _most_binding(base)
        if target is not None:
            sweep = engine.sensitivity(
                SensitivityRequest(
                    problem=problem, constraint=target, samples=60, reproductions=True
                )
            )
    return plot(problem, list(zip(lv, fam.reproductions, strict=True)), sweep, output)


def _most_binding(rep: Reproduction) -> str | None:
    point = [c for c in rep.constraints if c.kind == "point" and c.active and c.dual > 0]
    unique = [c for c in point if c.dual_unique] or point
    return max(unique, key=lambda c: c.dual).id if unique else None


def plot(
    problem: Problem,
    reproductions: list[tuple[float, Reproduction]],
    sweep: SensitivityResult | None,
    output: Path,
) -> Path:
    """Write the figure to `output` (PNG) and return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    ncols = 2 if sweep is not None else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6.5 * ncols, 5.2), squeeze=False)
    ax = axes[0, 0]
    d = problem.dim
    dims = problem.obstacle_dim_list[:2] if problem.obstacles else list(range(min(d, 2)))
    one_d = d == 1 or len(dims) == 1

    def coords(rows: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        if one_d:
            return np.linspace(0, problem.n_nodes - 1, n), rows[:, dims[0]]
        return rows[:, dims[0]], rows[:, dims[1]]

    for k, demo in enumerate(problem.demonstrations):
        pts = np.asarray(demo.points)
        ax.plot(
            *coords(pts, len(pts)),
            color="0.25",
            ls="--",
            lw=1.5,
            label="demonstration" if k == 0 else None,
        )
    cmap = plt.get_cmap("viridis")
    for i, (level, rep) in enumerate(reproductions):
        x = np.asarray(rep.reproduction)
        conf = rep.confidence if rep.confidence is not None else 0.0
        colour = cmap(i / max(len(reproductions) - 1, 1)) if len(reproductions) > 1 else "C3"
        label = f"reproduction (confidence {conf:.2f})"
        if problem.obstacles:
            label = f"sigma_s = {level:.2f}, confidence {conf:.2f}"
        ax.plot(*coords(x, len(x)), color=colour, lw=2.2, alpha=0.35 + 0.65 * conf, label=label)
    rep0 = reproductions[0][1]
    for c, res in zip(problem.constraints, rep0.constraints, strict=False):
        j = problem.node_index(c.node)
        if one_d:
            cx, cy = float(j), c.center[dims[0]]
        elif c.dims is not None and not set(dims) <= set(c.dims):
            continue
        else:
            cx, cy = c.center[dims[0]], c.center[dims[1]]
        ax.plot([cx], [cy], marker="o", ms=7, mfc="white", mec="k", zorder=5)
        ax.annotate(
            f"{c.id}\nlambda={res.dual:.3g}",
            (cx, cy),
            textcoords="offset points",
            xytext=(6, 6),
            fontsize=8,
        )
    if not one_d:
        for o in problem.obstacles:
            if isinstance(o, BoxObstacle):
                lo = (o.min[dims[0]], o.min[dims[1]])
                ax.add_patch(
                    Rectangle(
                        lo,
                        o.max[dims[0]] - lo[0],
                        o.max[dims[1]] - lo[1],
                        color="0.6",
                        alpha=0.5,
                        label=f"obstacle {o.id}",
                    )
                )
            else:
                ax.add_patch(
                    Circle(
                        (o.center[dims[0]], o.center[dims[1]]),
                        o.radius,
                        color="0.6",
                        alpha=0.5,
                        label=f"obstacle {o.id}",
                    )
                )
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("node" if one_d else f"x[{dims[0]}]")
    ax.set_ylabel(f"x[{dims[0]}]" if one_d else f"x[{dims[1]}]")
    ax.set_title("Demonstration and reproduction")
    ax.legend(fontsize=8, loc="best")
    if sweep is not None:
        ax2 = axes[0, 1]
        u = np.array([s.u for s in sweep.samples])
        p = np.array([s.objective for s in sweep.samples])
        lb = np.array([s.lower_bound for s in sweep.samples])
        ax2.plot(u, p, "C0", lw=2.2, label="p*(u)")
        ax2.plot(u, lb, "C1--", lw=1.5, label="p*(0) - lambda u (lower bound)")
        if sweep.u_upper is not None:
            ax2.axvline(sweep.u_upper, color="0.4", ls=":", label=f"u_upper = {sweep.u_upper:.4g}")
        ax2.set_ylim(p.min() - 0.1 * np.ptp(p) - 1e-12, p.max() + 0.1 * np.ptp(p) + 1e-12)
        ax2.set_xlabel(f"perturbation u of {sweep.constraint!r}")
        ax2.set_ylabel("optimal objective p*(u)")
        ax3 = ax2.twinx()
        conf = [s.confidence if s.confidence is not None else np.nan for s in sweep.samples]
        ax3.plot(u, conf, "C2", lw=1.2, alpha=0.7, label="confidence")
        ax3.set_ylim(-0.05, 1.05)
        ax3.set_ylabel("confidence")
        lines = ax2.get_legend_handles_labels()
        extra = ax3.get_legend_handles_labels()
        ax2.legend(lines[0] + extra[0], lines[1] + extra[1], fontsize=8, loc="upper right")
        ax2.set_title("Perturbation analysis")
    fig.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=130)
    plt.close(fig)
    return output
