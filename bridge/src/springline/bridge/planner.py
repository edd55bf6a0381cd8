"""Planning an execution: a Cartesian tool path becomes a checked joint trajectory.

IK along the path from the robot's current configuration, then the time law from that
configuration (at rest) through every IK solution to rest at the last one. Refusals carry
the index of the offending node so that the caller can name it in a problem document.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from springline.schemas.robot import ExecuteRequest, Plan, QuaternionPath

from .ik import IKError, IKOptions, solve_path
from .model import RobotModel, rotation_from_xyzw
from .timelaw import JointTrajectory, TimeLawError, TimeLawOptions, plan_trajectory

STATS_DT = 0.02
"""Sampling step (s) of the plan's reported peak velocity and path deviation (cheap, coarse)."""


PLANNING_TITLES: dict[str, str] = {
    "unreachable": "Unreachable waypoint",
    "joint-jump": "Joint jump",
    "limits": "Joint limits",
    "path-tolerance": "Path tolerance",
    "not-at-start": "Not at start",
    "too-large": "Path too large",
}
"""Problem-document title of each `PlanningError.kind` (its type is `<base>/<kind>`)."""


class PlanningError(ValueError):
    """A refused plan: `kind` is a key of `PLANNING_TITLES`; `node` the offending node's index."""

    def __init__(self, kind: str, node: int | None, detail: str) -> None:
        super().__init__(detail)
        self.kind = kind
        self.node = node
        self.detail = detail


@dataclass(frozen=True)
class PlannedExecution:
    """What the streaming loop needs: the wire `Plan` and the trajectory itself."""

    plan: Plan
    trajectory: JointTrajectory
    targets: np.ndarray


def plan_execution(
    robot: RobotModel,
    request: ExecuteRequest,
    points: np.ndarray,
    q_current: np.ndarray,
    execution: str,
    ik_options: IKOptions | None = None,
    timelaw_options: TimeLawOptions | None = None,
) -> PlannedExecution:
    """Plan `points` (shape (n, 3), tool path in metres) from `q_current` (rad).

    Raises `PlanningError` for an unreachable node, a joint jump between nodes, or a
    trajectory that would leave the joint limits.
    """
    t_start = time.perf_counter()
    points = np.atleast_2d(np.asarray(points, dtype=float))
    q_current = np.asarray(q_current, dtype=float)
    rotations = _rotations(robot, request, len(points), q_current)
    try:
        ik = solve_path(robot, points, q_current, rotations, ik_options)
    except IKError as exc:
        kind = "joint-jump" if "jump" in exc.reason else "unreachable"
        raise PlanningError(kind, exc.index, f"node {exc.index}: {exc.reason}") from exc
    limits = robot.limits.scaled(request.speed_scale)
    try:
        traj = plan_trajectory(np.vstack([q_current, ik.joint_path]), limits, timelaw_options)
    except TimeLawError as exc:
        node = max(exc.index, 0)
        raise PlanningError("limits", node, f"node {node}: {exc.reason}") from exc
    planning_ms = (time.perf_counter() - t_start) * 1e3
    _, _, v, _ = traj.sample(STATS_DT)
    peak = float(np.max(np.abs(v) / robot.limits.velocity)) if len(v) else 0.0
    plan = Plan(
        stamp=time.time(),
        execution=execution,
        robot=robot.name,
        duration=traj.duration,
        joint_names=robot.joint_names,
        joint_path=ik.joint_path.tolist(),
        times=traj.node_times[1:].tolist(),
        start_position=q_current.tolist(),
        max_ik_residual=ik.max_residual,
        ik_residuals=ik.position_residuals.tolist(),
        ik_rotation_residuals=ik.rotation_residuals.tolist(),
        peak_velocity_ratio=peak,
        speed_scale=request.speed_scale,
        rate_hz=request.rate_hz,
        dry_run=request.dry_run,
        planning_ms=planning_ms,
    )
    return PlannedExecution(plan, traj, points)


def _rotations(
    robot: RobotModel, request: ExecuteRequest, n: int, q_current: np.ndarray
) -> np.ndarray | None:
    """Per-node tool rotations (shape (n, 3, 3)) for the orientation mode, or None (free)."""
    if request.orientation == "free":
        return None
    if request.orientation == "hold":
        return np.repeat(robot.fk(q_current).rotation[None], n, axis=0)
    assert isinstance(request.orientation, QuaternionPath)
    return np.array([rotation_from_xyzw(np.array(q)) for q in request.orientation.quaternions])
