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


def plot_demo(output: Path, report: dict, **arrays: np.ndarray) -> Path:
    """Write the demo's figure (`demo_figure`) to `output` (PNG) and return the path."""
    import matplotlib.pyplot as plt

    fig = demo_figure(report, **arrays)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output


def demo_figure(
    report: dict,
    *,
    recorded: np.ndarray,
    path: np.ndarray,
    tool: np.ndarray,
    centers: np.ndarray,
    q: np.ndarray,
    t: np.ndarray,
):
    """The demo's report figure: the tool paths in 3-D and from above (demonstration, the
    reproduction coloured by confidence, the executed path, start, goal and the constraints
    that shape it, with their x-y L1 balls), each constraint's dual and confidence, and the
    joint positions over time. `centers` holds each constraint's centre, in report order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    rep = report["reproduction"]
    rows = rep["constraints"]
    n = len(path)
    conf = np.zeros(n)
    for c in rows:
        conf[c["node"]] = max(conf[c["node"]], c["confidence"] or 0.0)
    seg_conf = np.maximum(conf[:-1], conf[1:])
    shaping = [i for i, c in enumerate(rows) if c["active"] and c["dual"] > 0]
    cmap, norm = plt.get_cmap("viridis"), Normalize(0.0, 1.0)

    fig = plt.figure(figsize=(14, 10.5), layout="constrained")
    grid = fig.add_gridspec(2, 2, height_ratios=[1.25, 1])
    ax3 = fig.add_subplot(grid[0, 0], projection="3d", computed_zorder=False)
    top = fig.add_subplot(grid[0, 1])
    duals = fig.add_subplot(grid[1, 0])
    joints = fig.add_subplot(grid[1, 1])

    # 3-D tool paths
    ax3.plot(*recorded.T, color="0.5", ls="--", lw=1.2)
    segments = np.stack([path[:-1], path[1:]], axis=1)
    ax3.add_collection3d(Line3DCollection(segments, colors=cmap(norm(seg_conf)), linewidths=5))
    ax3.plot(*tool.T, color="crimson", lw=0.9)
    marks = {"depthshade": False, "edgecolor": "k", "zorder": 5}
    ax3.scatter(*path[0], s=90, marker="o", color="limegreen", **marks)
    ax3.scatter(*path[-1], s=180, marker="*", color="gold", **marks)
    via = centers[shaping]
    ax3.scatter(*via.T, s=28, marker="D", facecolor="white", **marks)
    span = np.ptp(np.vstack([recorded, path]), axis=0)
    ax3.set_box_aspect(np.maximum(span, 0.05 * span.max()))
    ax3.set_xlabel("x (m)", labelpad=8)
    ax3.set_ylabel("y (m)", labelpad=8)
    ax3.set_zlabel("z (m)", labelpad=8)
    ax3.set_title("Tool paths in the robot's base frame")

    # top view: the x-y constraints the paper puts on every node
    top.plot(*recorded[:, :2].T, color="0.5", ls="--", lw=1.2)
    for i in shaping:
        cx, cy = centers[i][:2]
        r = rows[i]["radius"]
        diamond = [(cx - r, cy), (cx, cy + r), (cx + r, cy), (cx, cy - r)]
        top.add_patch(Polygon(diamond, closed=True, fill=False, ec="0.35", lw=0.8, ls=":"))
    top.add_collection(
        LineCollection(segments[:, :, :2], colors=cmap(norm(seg_conf)), linewidths=5)
    )
    top.plot(*tool[:, :2].T, color="crimson", lw=0.9)
    top.plot(*path[0, :2], marker="o", ms=10, color="limegreen", mec="k", ls="none")
    top.plot(*path[-1, :2], marker="*", ms=15, color="gold", mec="k", ls="none")
    top.plot(*via[:, :2].T, marker="D", ms=5, mfc="white", mec="k", ls="none")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("Seen from above: x and y held in L1 balls of radius (1 - σ) 0.05 m")
    fig.colorbar(
        ScalarMappable(norm, cmap),
        ax=top,
        shrink=0.85,
        label="confidence σ_c of the node's constraint (0: it does not shape the path)",
    )

    # every constraint's dual and confidence
    nodes = np.array([c["node"] for c in rows])
    dual = np.array([c["dual"] for c in rows])
    duals.bar(nodes, dual, color=["C0" if c["active"] else "0.75" for c in rows], width=0.8)
    duals.set_xlabel("node (constraint xy_<node>)")
    duals.set_ylabel("dual λ (how much p* leans on it)")
    duals.set_xlim(-1, n)
    right = duals.twinx()
    right.plot(nodes, conf[nodes], ls="none", marker="o", ms=4, color="C1")
    right.set_ylim(0, 1.05)
    right.set_ylabel("confidence σ_c", color="C1")
    overall = rep["confidence"]
    duals.set_title(
        f"Constraints: {len(shaping)} of {len(rows)} shape it; confidence "
        f"{'-' if overall is None else f'{overall:.2g}'} (the least of those)"
    )

    # joint positions
    ex = report["execution"]
    t0 = t - t[0]
    for j in range(q.shape[1]):
        (line,) = joints.plot(t0, q[:, j], lw=1.2)
        joints.annotate(
            f"j{j + 1}", (t0[-1], q[-1, j]), xytext=(4, 0), textcoords="offset points",
            va="center", fontsize=8, color=line.get_color(),
        )  # fmt: skip
    joints.set_xlim(0, t0[-1] * 1.06)
    joints.set_xlabel("time (s)")
    joints.set_ylabel("joint position (rad)")
    joints.set_title(
        f"Joints: {ex['joint_limit_violations']} limit violations in {ex['joint_states']} states"
    )

    handles = [
        Line2D([], [], color="0.5", ls="--", lw=1.2, label="demonstration (recorded)"),
        Line2D([], [], color=cmap(0.6), lw=5, label=f"reproduction, σ = {rep['sigma']:g}"),
        Line2D([], [], color="crimson", lw=0.9, label="executed (FK of joint states)"),
        Line2D([], [], color="limegreen", mec="k", ls="none", marker="o", ms=9, label="start"),
        Line2D([], [], color="gold", mec="k", ls="none", marker="*", ms=13, label="goal"),
        Line2D([], [], mfc="white", mec="k", ls="none", marker="D", ms=6, label="via: shaping"),
        Line2D([], [], color="C0", lw=6, label="dual λ"),
        Line2D([], [], color="C1", ls="none", marker="o", ms=5, label="confidence σ_c"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=9)
    fig.suptitle(
        f"Box opening on the Jaco2: skill {report['skill']['id']}, reproduction {rep['id']}, "
        f"execution {ex['id']} ({ex['state']})",
        fontsize=11,
    )
    return fig
