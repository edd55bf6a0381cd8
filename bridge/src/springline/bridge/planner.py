"""Planning an execution: a Cartesian tool path becomes a checked joint trajectory.

When the tool is not at node 0, a straight Cartesian approach to it comes first (refused
past `max_approach`), ending at rest there. Each part is a joint spline that keeps the tool
within `path_tolerance` of its polyline (`path.build_joint_path`) and a jerk-limited motion
along it (`timelaw.plan_motion`). The trajectory is then sampled at 1 kHz, and the tool's
distance from the path and angle from the requested orientation are measured by forward
kinematics at every sample before anything moves: a plan that passes either bound is
refused (`path-tolerance`, naming the node). Refusals carry the index of the offending node
so that the caller can name it in a problem document.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.spatial.transform import Rotation

from springline.schemas.robot import (
    Approach,
    ExecuteRequest,
    Plan,
    QuaternionPath,
    TrajectorySamples,
)

from .kinematics import BatchFK, rotation_angles
from .model import Limits, RobotModel
from .path import (
    NARROW,
    JointPath,
    PathError,
    PathOptions,
    RotationAt,
    build_joint_path,
    constant_rotation,
    slerp_rotations,
)
from .timelaw import JointTrajectory, PathMotion, TimeLawError, TimeLawOptions, plan_motion

CHECK_DT = 1e-3
"""Sampling step (s) of the check of the whole trajectory (what the issue calls 1 kHz)."""

WINDOW = 0.025
"""Arc length (m) around a sample's path parameter searched for its nearest path point."""

AT_START = 1e-5
"""Tool distance (m) from node 0 under which no approach is planned."""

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


@cache
def _fk(robot: RobotModel) -> BatchFK:
    """The vectorised forward kinematics of one robot model (built once)."""
    return BatchFK(robot.model, robot.tool_id)


def plan_execution(
    robot: RobotModel,
    request: ExecuteRequest,
    points: np.ndarray,
    q_current: np.ndarray,
    execution: str,
    path_options: PathOptions | None = None,
    timelaw_options: TimeLawOptions | None = None,
) -> PlannedExecution:
    """Plan `points` (shape (n, 3), tool path in metres) from `q_current` (rad).

    Raises `PlanningError` for a node that cannot be reached or followed within the
    tolerances, a start farther than `max_approach`, or a motion outside the joint limits.
    """
    t_start = time.perf_counter()
    points = np.atleast_2d(np.asarray(points, dtype=float))
    q_current = np.asarray(q_current, dtype=float)
    fk = _fk(robot)
    tol, rtol = request.path_tolerance, request.orientation_tolerance
    limits = robot.limits.scaled(request.speed_scale)
    start = robot.fk(q_current)
    rotation_main, rotation_0 = _requested(robot, request, points, start.rotation)
    parts: list[tuple[JointPath, PathMotion]] = []
    approach: Approach | None = None
    distance = float(np.linalg.norm(start.translation - points[0]))
    if distance > request.max_approach:
        raise PlanningError(
            "not-at-start",
            0,
            f"node 0: the tool is {distance * 1e3:.1f} mm from node 0, farther than max_approach "
            f"({request.max_approach * 1e3:g} mm); move the robot nearer first",
        )
    q0 = q_current
    if distance > AT_START:
        line = np.vstack([start.translation, points[0]])
        rot = None if rotation_0 is None else _between(start.rotation, rotation_0, distance)
        path, motion = _part(
            robot,
            fk,
            line,
            q_current,
            rot,
            tol,
            rtol,
            limits,
            path_options,
            timelaw_options,
            lambda _s: 0,
        )
        parts.append((path, motion))
        q0 = np.asarray(path.spline(path.spline.t[-1]))
        approach = Approach(
            distance=distance, duration=motion.duration, start=start.translation.tolist()
        )
    elif (
        rotation_0 is not None
        and float(rotation_angles(start.rotation[None], rotation_0)[0]) > rtol
    ):
        raise PlanningError(
            "not-at-start",
            0,
            "node 0: the tool is at node 0 but not in its orientation "
            "(a rotation in place is not planned)",
        )
    main = _part(
        robot, fk, points, q0, rotation_main, tol, rtol, limits, path_options, timelaw_options, None
    )
    parts.append(main)
    traj = JointTrajectory([m for _, m in parts])
    check = _certify(traj, parts, fk, tol, rtol)
    node_t = _node_times(main[0], check)
    q_nodes, _, _, _ = traj.evaluate(node_t)
    pos_nodes, rot_nodes = fk(q_nodes)
    node_err = np.linalg.norm(pos_nodes - points, axis=1)
    node_rot = (
        np.zeros(len(points))
        if rotation_main is None
        else rotation_angles(rot_nodes, rotation_main(main[0].polyline.arc))
    )
    planning_ms = (time.perf_counter() - t_start) * 1e3
    plan = Plan(
        stamp=time.time(),
        execution=execution,
        robot=robot.name,
        duration=traj.duration,
        joint_names=robot.joint_names,
        joint_path=q_nodes.tolist(),
        times=node_t.tolist(),
        start_position=q_current.tolist(),
        max_ik_residual=max(p.max_ik_residual for p, _ in parts),
        ik_residuals=node_err.tolist(),
        ik_rotation_residuals=node_rot.tolist(),
        path_tolerance=tol,
        max_path_deviation=check.max_deviation,
        max_orientation_deviation=check.max_rotation,
        approach=approach,
        peak_velocity_ratio=check.peak_velocity_ratio(robot.limits.velocity),
        speed_scale=request.speed_scale,
        rate_hz=request.rate_hz,
        dry_run=request.dry_run,
        planning_ms=planning_ms,
        samples=None if request.sample_hz is None else _samples(traj, fk, request.sample_hz),
    )
    return PlannedExecution(plan, traj, points)


def _part(
    robot: RobotModel,
    fk: BatchFK,
    points: np.ndarray,
    q_start: np.ndarray,
    rotation: RotationAt | None,
    tol: float,
    rtol: float,
    limits: Limits,
    path_options: PathOptions | None,
    timelaw_options: TimeLawOptions | None,
    node_of: Callable[[float], int] | None,
) -> tuple[JointPath, PathMotion]:
    """One joint path and its motion; refusals become `PlanningError`."""
    try:
        path = build_joint_path(
            robot, fk, points, q_start, rotation, tol, rtol, path_options, node_of
        )
    except PathError as exc:
        raise PlanningError(exc.kind, exc.node, exc.detail) from exc
    try:
        motion = plan_motion(path.spline, limits, timelaw_options)
    except TimeLawError as exc:
        raise PlanningError("limits", None, exc.reason) from exc
    return path, motion


def _requested(
    robot: RobotModel, request: ExecuteRequest, points: np.ndarray, start_rotation: np.ndarray
) -> tuple[RotationAt | None, np.ndarray | None]:
    """The requested orientation along the path (by arc length) and at node 0, or None."""
    if request.orientation == "free":
        return None, None
    if request.orientation == "hold":
        return constant_rotation(start_rotation), start_rotation
    assert isinstance(request.orientation, QuaternionPath)
    quats = np.array(request.orientation.quaternions, dtype=float)
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    keep = np.concatenate([[True], step > 0])
    for i in np.flatnonzero(~keep):
        a = Rotation.from_quat(quats[i]).inv() * Rotation.from_quat(quats[i - 1])
        if a.magnitude() > request.orientation_tolerance:
            raise PlanningError(
                "path-tolerance",
                int(i),
                f"node {i}: repeats node {i - 1}'s position with another orientation "
                "(a rotation in place is not planned)",
            )
    rot_at = slerp_rotations(arc[keep], quats[keep])
    return rot_at, rot_at(np.array([0.0]))[0]


def _between(r0: np.ndarray, r1: np.ndarray, length: float) -> RotationAt:
    """Rotations slerped from r0 to r1 along a line of `length` (the approach)."""
    quats = Rotation.from_matrix(np.stack([r0, r1])).as_quat()
    return slerp_rotations(np.array([0.0, length]), quats)


@dataclass(frozen=True)
class Certificate:
    """What the 1 kHz check measured: samples, path parameter, the largest deviations."""

    t: np.ndarray
    s: np.ndarray  # arc length of the nearest main-path point at each sample (-1 before)
    velocity: np.ndarray
    max_deviation: float
    max_rotation: float | None

    def peak_velocity_ratio(self, vmax: np.ndarray) -> float:
        """max |v| / (unscaled) velocity limit over the samples."""
        return float(np.max(np.abs(self.velocity) / vmax)) if len(self.velocity) else 0.0


def _certify(
    traj: JointTrajectory,
    parts: list[tuple[JointPath, PathMotion]],
    fk: BatchFK,
    tol: float,
    rtol: float,
) -> Certificate:
    """Sample every millisecond and measure each part's tool against its own path; refuse
    the plan (`path-tolerance`, naming the node) past either tolerance."""
    ts = np.append(np.arange(0.0, traj.duration, CHECK_DT), traj.duration)
    q, v, _, _ = traj.evaluate(ts)
    pos, rot = fk(q)
    which = np.clip(np.searchsorted(traj.offsets, ts, side="right") - 1, 0, len(parts) - 1)
    s_main = np.full(len(ts), -1.0)
    worst_d, worst_r = 0.0, None if parts[-1][0].rotation_at is None else 0.0
    for k, (path, motion) in enumerate(parts):
        mask = which == k
        s = motion.s(ts[mask] - traj.offsets[k])[0]
        dist, arc = path.polyline.nearest(pos[mask], s, NARROW, WINDOW + 10 * tol)
        last = k == len(parts) - 1

        def name(i: int, path: JointPath = path, arc: np.ndarray = arc, last: bool = last) -> int:
            if not last:
                return 0
            return int(np.searchsorted(path.polyline.arc, arc[i], side="right") - 1)

        if len(dist) and dist.max() > tol:
            i = int(np.argmax(dist))
            node = name(i)
            raise PlanningError(
                "path-tolerance",
                node,
                f"node {node}: the tool would pass {dist[i] * 1e3:.3f} mm from the path "
                f"(path_tolerance {tol * 1e3:g} mm) at t = {ts[mask][i]:.3f} s",
            )
        worst_d = max(worst_d, float(dist.max(initial=0.0)))
        if path.rotation_at is not None and np.any(mask):
            ang = rotation_angles(rot[mask], path.rotation_at(arc))
            if ang.max() > rtol:
                i = int(np.argmax(ang))
                node = name(i)
                raise PlanningError(
                    "path-tolerance",
                    node,
                    f"node {node}: the tool would turn {np.degrees(ang[i]):.3f} deg from the "
                    f"requested orientation (orientation_tolerance {np.degrees(rtol):.3f} deg)",
                )
            worst_r = max(worst_r or 0.0, float(ang.max()))
        if last:
            s_main[mask] = arc
    return Certificate(ts, s_main, v, worst_d, worst_r)


def _node_times(path: JointPath, check: Certificate) -> np.ndarray:
    """When the main part passes each node: the tool's nearest path point first reaches the
    node's arc length (interpolated between the 1 kHz samples)."""
    mask = check.s >= 0
    t, s = check.t[mask], np.maximum.accumulate(check.s[mask])
    return np.interp(path.polyline.arc, s, t, left=t[0], right=t[-1])


def _samples(traj: JointTrajectory, fk: BatchFK, rate_hz: float) -> TrajectorySamples:
    """The trajectory at `rate_hz`, with the tool positions (what a viewer or checker sees)."""
    ts, q, v, a = traj.sample(1.0 / rate_hz)
    pos, _ = fk(q)
    return TrajectorySamples(
        rate_hz=rate_hz,
        t=ts.tolist(),
        positions=q.tolist(),
        velocities=v.tolist(),
        accelerations=a.tolist(),
        tool_positions=pos.tolist(),
    )
