"""What `springline demo` reports: the skill and reproduction it stored, every constraint's
dual, u_upper and confidence, and the execution's figures (report.json, full precision), with
a summary for people (rounded) and the figure (`plotting.plot_demo`)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from springline.schemas.service import StoredReproduction


@dataclass(frozen=True)
class DemoRun:
    """Everything the demo saw: the task, what the service stored, what the robot did."""

    skill_id: str
    skill_name: str
    sigma: float
    recorded: np.ndarray
    """The whole recorded demonstration, (248, 3) tool positions (m)."""
    nodes: np.ndarray
    """The demonstration reduced to the skill's nodes (50, 3)."""
    stored: StoredReproduction
    plan: dict[str, Any]
    states: list[dict[str, Any]]
    statuses: list[dict[str, Any]]
    final: dict[str, Any]


def _constraint_rows(stored: StoredReproduction) -> list[dict[str, Any]]:
    return [
        {
            "id": c.id,
            "node": c.node,
            "dual": c.dual,
            "dual_unique": c.dual_unique,
            "active": c.active,
            "radius": c.radius,
            "value": c.value,
            "u_upper": c.u_upper,
            "confidence": c.confidence,
        }
        for c in stored.result.constraints
    ]


def build_report(run: DemoRun, model: Any) -> tuple[dict[str, Any], np.ndarray]:
    """The report (JSON-ready) and the executed tool path (FK of the robot's joint states).

    `model` is the robot's `RobotModel` (forward kinematics and joint limits).
    """
    result = run.stored.result
    path = np.asarray(result.reproduction, dtype=float)
    q = np.array([s["position"] for s in run.states], dtype=float)
    tool = np.array([model.fk_position(row) for row in q[:: max(1, len(q) // 600)]])
    end = np.asarray(model.fk_position(q[-1]))
    lo, hi = model.limits.lower, model.limits.upper
    violations = int(np.sum((q < lo - 1e-9) | (q > hi + 1e-9)))
    execution = run.plan["execution"]
    mine = [s for s in run.statuses if s.get("execution") == execution]
    tracking = [s["tracking_error"] for s in mine if s.get("tracking_error") is not None]
    final = run.final
    shaping = [c.id for c in result.constraints if c.active and c.dual > 0]
    report: dict[str, Any] = {
        "state": final.get("state"),
        "message": final.get("message", ""),
        "skill": {"id": run.skill_id, "name": run.skill_name},
        "reproduction": {
            "id": run.stored.id,
            "skill_id": run.stored.skill_id,
            "sigma": run.sigma,
            "nodes": len(path),
            "objective": result.objective,
            "energies": result.energies.model_dump(),
            "confidence": result.confidence,
            "shaping": shaping,
            "solver": {"name": result.solver.name, "status": result.solver.status},
            "constraints": _constraint_rows(run.stored),
        },
        "execution": {
            "id": execution,
            "state": final.get("state"),
            "duration_s": run.plan["duration"],
            "waypoints": len(run.plan["joint_path"]),
            "speed_scale": run.plan.get("speed_scale"),
            "rate_hz": run.plan.get("rate_hz"),
            "planning_ms": run.plan.get("planning_ms"),
            "max_ik_residual_m": run.plan.get("max_ik_residual"),
            "max_path_deviation_m": run.plan.get("max_path_deviation"),
            "peak_velocity_ratio": run.plan.get("peak_velocity_ratio"),
            "approach_m": (run.plan.get("approach") or {}).get("distance", 0.0),
            "max_tracking_error_m": max(tracking) if tracking else None,
            "final_tool_error_m": float(np.linalg.norm(end - path[-1])),
            "period_p50_s": final.get("period_p50"),
            "period_p99_s": final.get("period_p99"),
            "period_max_s": final.get("period_max"),
            "commands": final.get("commands"),
            "joint_states": len(q),
            "joint_limit_violations": violations,
        },
    }
    # the figures earlier readers of report.json take from its top level
    for key in ("duration_s", "waypoints", "final_tool_error_m", "joint_states"):
        report[key] = report["execution"][key]
    report["sigma"] = run.sigma
    report["max_ik_residual_m"] = report["execution"]["max_ik_residual_m"]
    report["joint_limit_violations"] = violations
    return report, tool


def write_report(output: Path, report: dict[str, Any]) -> Path:
    """report.json in `output`, every number at full precision."""
    path = output / "report.json"
    path.write_text(json.dumps(report, indent=2))
    return path


def _g(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def _c(value: float | None) -> str:
    """A confidence for people: three decimals."""
    return "-" if value is None else f"{value:.3f}"


def _mm(value: float | None) -> str:
    if value is None:
        return "-"
    return f"{value * 1e3:.2f} mm" if value >= 1e-5 else f"{value * 1e3:.1g} mm"


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value * 1e3:.2f} ms"


def summary(report: dict[str, Any]) -> list[str]:
    """The report for people: rounded figures, the constraints that shape the reproduction."""
    rep, ex = report["reproduction"], report["execution"]
    rows = {c["id"]: c for c in rep["constraints"]}
    lines = [
        f"skill {report['skill']['id']} ({report['skill']['name']}), "
        f"reproduction {rep['id']} at sigma = {rep['sigma']:g}",
        f"p* = {rep['objective']:.4f}, confidence {_c(rep['confidence'])} "
        f"(the least among the {len(rep['shaping'])} of {len(rows)} constraints that shape it)",
        "  constraint  node      dual   u_upper (mm)  confidence",
    ]
    for cid in rep["shaping"]:
        c = rows[cid]
        u = "-" if c["u_upper"] is None else f"{c['u_upper'] * 1e3:.2f}"
        lines.append(
            f"  {cid:<10} {c['node']:>5} {c['dual']:>9.4f} {u:>14} {_c(c['confidence']):>11}"
        )
    lines += [
        f"execution {ex['id']}: {ex['state']}, {ex['waypoints']} waypoints in "
        f"{ex['duration_s']:.1f} s (planned in {_g(ex['planning_ms'])} ms), IK residual "
        f"{_mm(ex['max_ik_residual_m'])}, path deviation {_mm(ex['max_path_deviation_m'])}",
        f"tracking error at most {_mm(ex['max_tracking_error_m'])}, tool "
        f"{_mm(ex['final_tool_error_m'])} from the last node, stream period p50 "
        f"{_ms(ex['period_p50_s'])}, p99 {_ms(ex['period_p99_s'])}, "
        f"{ex['joint_limit_violations']} joint limit violations in {ex['joint_states']} states",
    ]
    if report["message"]:
        lines.append(f"the bridge says: {report['message']}")
    return lines
