"""Inverse kinematics along a Cartesian path: damped least squares on the Pinocchio model.

Each waypoint is solved starting from the previous solution (the first from the robot's current
configuration), so consecutive solutions stay on one branch and usually converge in 1-3
iterations. The redundant degrees of freedom are steered toward the rest posture through the
exact null-space projector `I - pinv(J) J` (a projector built from the damped inverse leaks
into the task and stalls convergence: ROBOTICS.md 3.3). Joint limits are respected by clipping
every iterate into the URDF range. Orientation is optional: position only (`targets` only), or
one rotation per waypoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import RobotModel


class IKError(ValueError):
    """A waypoint the IK refuses, with its index and the reason (unreachable, joint jump)."""

    def __init__(self, index: int, reason: str, residual: float | None = None) -> None:
        super().__init__(f"waypoint {index}: {reason}")
        self.index = index
        self.reason = reason
        self.residual = residual


@dataclass(frozen=True)
class IKOptions:
    """Tolerances and bounds of the path IK.

    `position_tol` (m) and `rotation_tol` (rad) end the iteration; a waypoint whose residual
    after `max_iterations` exceeds `reach_position`/`reach_rotation` is refused as unreachable;
    consecutive solutions further apart than `max_joint_step` (rad, any joint) are refused as a
    joint jump. The first waypoint, reached from wherever the robot is, may take
    `first_iterations` and is exempt from the jump bound (the time law moves there first).
    """

    position_tol: float = 1e-5
    rotation_tol: float = 1e-5
    reach_position: float = 1e-4
    reach_rotation: float = 1e-3
    max_iterations: int = 60
    first_iterations: int = 400
    damping: float = 1.0
    posture_gain: float = 0.05
    max_step: float = 0.2
    max_joint_step: float = 0.35
    limit_margin: float = 1e-3


@dataclass(frozen=True)
class IKResult:
    """Joint path, shape (n, n_joints), with per-waypoint residuals (metres and radians)."""

    joint_path: np.ndarray
    position_residuals: np.ndarray
    rotation_residuals: np.ndarray
    iterations: np.ndarray

    @property
    def max_residual(self) -> float:
        """Largest position residual over the path (metres)."""
        return float(self.position_residuals.max(initial=0.0))


def solve_path(
    robot: RobotModel,
    targets: np.ndarray,
    q_start: np.ndarray,
    rotations: np.ndarray | None = None,
    options: IKOptions | None = None,
) -> IKResult:
    """Solve IK for every waypoint of `targets` (shape (n, 3), metres, base frame).

    `rotations` (shape (n, 3, 3)) adds orientation; `q_start` (shape (n_joints,)) is the robot's
    current configuration. Raises `IKError` naming the first waypoint that is unreachable or
    would need a joint jump larger than `options.max_joint_step`.
    """
    opts = options or IKOptions()
    targets = np.atleast_2d(np.asarray(targets, dtype=float))
    if targets.shape[1] != 3:
        raise ValueError(f"targets must have 3 columns (x, y, z), got {targets.shape[1]}")
    n = len(targets)
    if rotations is not None and len(rotations) != n:
        raise ValueError(f"expected {n} rotations, got {len(rotations)}")
    q = np.clip(np.asarray(q_start, dtype=float), *_bounds(robot, opts))
    path = np.empty((n, robot.nq))
    pos_res = np.empty(n)
    rot_res = np.zeros(n)
    iters = np.empty(n, dtype=int)
    for i in range(n):
        rot = None if rotations is None else rotations[i]
        budget = opts.first_iterations if i == 0 else opts.max_iterations
        q_new, ep, er, k = solve_one(robot, targets[i], q, rot, opts, budget)
        if ep > opts.reach_position or er > opts.reach_rotation:
            raise IKError(
                i,
                f"unreachable: residual {ep * 1000:.3f} mm, {er:.4f} rad after {k} iterations",
                ep,
            )
        if i > 0:
            jump = float(np.max(np.abs(q_new - q)))
            if jump > opts.max_joint_step:
                raise IKError(
                    i, f"joint jump of {jump:.3f} rad exceeds the bound {opts.max_joint_step} rad"
                )
        path[i], pos_res[i], rot_res[i], iters[i] = q_new, ep, er, k
        q = q_new
    return IKResult(path, pos_res, rot_res, iters)


def solve_one(
    robot: RobotModel,
    target: np.ndarray,
    q0: np.ndarray,
    rotation: np.ndarray | None,
    opts: IKOptions,
    max_iterations: int,
) -> tuple[np.ndarray, float, float, int]:
    """One waypoint: returns (q, position residual, rotation residual, iterations)."""
    model, data, fid = robot.model, robot.data, robot.tool_id
    lo, hi = _bounds(robot, opts)
    goal = None if rotation is None else pin.SE3(np.asarray(rotation), np.asarray(target))
    q = q0.copy()
    m = 3 if goal is None else 6
    eye = np.eye(m)
    for k in range(max_iterations + 1):
        pin.framesForwardKinematics(model, data, q)
        oMf = data.oMf[fid]
        if goal is None:
            err = target - oMf.translation
            ep, er = math.sqrt(err @ err), 0.0
        else:
            iMd = oMf.actInv(goal)
            err = pin.log6(iMd).vector
            dp = target - oMf.translation
            ep, er = math.sqrt(dp @ dp), math.sqrt(err[3:] @ err[3:])
        converged = ep <= opts.position_tol and er <= opts.rotation_tol
        if (converged and k > 0) or k == max_iterations:
            return q, ep, er, k
        if goal is None:
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            dq = J.T @ np.linalg.solve(J @ J.T + _damping(err, opts) * eye, err)
        else:
            J = -pin.Jlog6(iMd.inverse()) @ pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            dq = -J.T @ np.linalg.solve(J @ J.T + _damping(err, opts) * eye, err)
        if k == 0:
            if opts.posture_gain > 0.0:
                # One posture step per waypoint, in the exact null space of the task Jacobian.
                posture = opts.posture_gain * (robot.rest - q)
                dq = dq + posture - null_space_part(J, posture)
            elif converged:
                return q, ep, er, 0
        norm = float(np.max(np.abs(dq)))
        if norm > opts.max_step:
            dq *= opts.max_step / norm
        q = np.clip(q + dq, lo, hi)
    return q, ep, er, max_iterations  # pragma: no cover (the loop always returns)


def null_space_part(J: np.ndarray, x: np.ndarray) -> np.ndarray:
    """`pinv(J) @ J @ x`: the part of `x` (shape (n,)) that moves the task (J: (m, n)).

    `x - null_space_part(J, x)` is the exact null-space projection (I - pinv(J) J) x. For a
    well-conditioned J this is `J^T (J J^T)^-1 J x` (one small solve); near a singularity it
    falls back to the SVD pseudo-inverse, which drops the singular directions.
    """
    JJt = J @ J.T
    y = J @ x
    try:
        z = np.linalg.solve(JJt, y)
    except np.linalg.LinAlgError:
        z = None
    if z is None or not np.all(np.isfinite(z)) or np.abs(z).max() > 1e6 * (np.abs(y).max() + 1):
        return np.linalg.pinv(J) @ y
    return J.T @ z


def _damping(err: np.ndarray, opts: IKOptions) -> float:
    """Levenberg-Marquardt damping (Sugihara): proportional to the squared task error.

    Large far from the goal (stable steps), tiny close to it (fast final convergence even next
    to a singularity such as the straight-up pose, where a fixed damping stalls).
    """
    return opts.damping * float(err @ err) + 1e-10


def _bounds(robot: RobotModel, opts: IKOptions) -> tuple[np.ndarray, np.ndarray]:
    """Joint range the iterates are kept in: URDF limits shrunk by the margin."""
    return robot.limits.lower + opts.limit_margin, robot.limits.upper - opts.limit_margin
