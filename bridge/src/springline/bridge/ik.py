"""Inverse kinematics along a Cartesian path: damped least squares on the Pinocchio model.

Each waypoint is solved starting from the previous solution (the first from the robot's current
configuration), so consecutive solutions stay on one branch and usually converge in 1-3
iterations. The redundant degrees of freedom are
steered toward the rest posture through the exact null-space projector `I - pinv(J) J` (a
projector built from the damped inverse leaks into the task and stalls convergence:
ROBOTICS.md 3.3). Joint limits are kept by freezing a
joint that sits at its limit and is pushed outward and re-solving for the others, so iterates
at a limit do not stall. A waypoint the warm start does not solve is retried from seeded
restarts (perturbations of the previous solution, the rest posture, random configurations
inside the limits) and the solution closest to the previous one is kept. Consecutive solutions
may differ by a joint step that grows with the Cartesian distance between the waypoints.
Orientation is optional: position only (`targets` only), or one rotation per waypoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

try:  # Eigen's Cholesky through eigenpy (Pinocchio's own binding layer): 3x cheaper than numpy
    from eigenpy import LLT as _LLT
    from eigenpy import ComputationInfo as _Info
except ImportError:  # pragma: no cover (eigenpy ships with Pinocchio)
    _LLT = None

from .model import RobotModel


class IKError(ValueError):
    """A waypoint the IK refuses, with its index, the reason and its kind: `unreachable` (no
    solution within the residual bounds) or `joint-jump` (a solution too far from the last)."""

    def __init__(
        self,
        index: int,
        reason: str,
        residual: float | None = None,
        kind: str = "unreachable",
    ) -> None:
        super().__init__(f"waypoint {index}: {reason}")
        self.index = index
        self.reason = reason
        self.residual = residual
        self.kind = kind


@dataclass(frozen=True)
class IKOptions:
    """Tolerances, bounds and restart budget of the path IK.

    `position_tol` (m) and `rotation_tol` (rad) end the iteration; a waypoint not solved to
    them within `max_iterations` is retried from restarts, and one whose best residual still
    exceeds `reach_position`/`reach_rotation` is refused as unreachable. Consecutive solutions
    may differ by at most `max_joint_step + joint_step_per_metre * distance +
    joint_step_per_radian * rotation change` (rad, any joint; see `joint_step_bound`), else
    the waypoint is refused as a joint jump. The first waypoint, reached from wherever the
    robot is, may take `first_iterations` and is exempt from the jump bound (the time law moves
    there first).

    Restarts (only when the warm start fails): `restart_perturbations` gives the scales (rad)
    of normal perturbations of the previous solution, `restart_per_scale` seeds each; then the
    rest posture; then `restart_random` uniform configurations inside the limits (joints with
    a range over 2 pi drawn within pi of the previous solution). Each gets `restart_iterations`;
    a solution is pulled along its self-motion toward the previous one, and the closest is
    kept. `seed` makes the random seeds reproducible (per waypoint: `(seed, index)`). When
    every solution found is too far, the nearest `repair_candidates` are tried by re-solving the
    nodes before backward from them, shifting the self-motion gradually (see `_repair`).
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
    max_joint_step: float = 0.25
    joint_step_per_metre: float = 4.0
    joint_step_per_radian: float = 1.0
    limit_margin: float = 1e-3
    restart_perturbations: tuple[float, ...] = (0.03, 0.1, 0.3)
    restart_per_scale: int = 2
    restart_random: int = 8
    restart_iterations: int = 150
    seed: int = 0
    repair_candidates: int = 3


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


def joint_step_bound(opts: IKOptions, distance: float, angle: float = 0.0) -> float:
    """Largest joint step (rad, any joint) allowed between waypoints `distance` m apart.

    Grows linearly with the Cartesian distance and the rotation change (`angle`, rad): widely
    spaced nodes legitimately need larger steps, while a branch flip between close nodes
    (a step of a radian or more over millimetres) stays refused.
    """
    return (
        opts.max_joint_step
        + opts.joint_step_per_metre * distance
        + (opts.joint_step_per_radian * angle)
    )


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
    would need a joint step larger than `joint_step_bound` for its spacing.

    The posture steering is a preference, never a cause of refusal: a path refused with it is
    solved again without it (pure minimal-motion tracking), since drifting along the self-motion
    can lead the arm toward a limit or the wrist singularity that the path itself avoids (an
    unreachable waypoint, already retried from restarts, is not solved again).
    """
    opts = options or IKOptions()
    targets = np.atleast_2d(np.asarray(targets, dtype=float))
    if targets.shape[1] != 3:
        raise ValueError(f"targets must have 3 columns (x, y, z), got {targets.shape[1]}")
    n = len(targets)
    if rotations is not None:
        rotations = np.asarray(rotations, dtype=float)
        if len(rotations) != n:
            raise ValueError(f"expected {n} rotations, got {len(rotations)}")
    q_start = np.asarray(q_start, dtype=float)
    try:
        return _track(robot, targets, q_start, rotations, opts)
    except IKError as exc:
        if opts.posture_gain <= 0.0 or exc.kind != "joint-jump":
            raise
        try:
            return _track(robot, targets, q_start, rotations, replace(opts, posture_gain=0.0))
        except IKError:
            pass
        raise exc


def _track(
    robot: RobotModel,
    targets: np.ndarray,
    q_start: np.ndarray,
    rotations: np.ndarray | None,
    opts: IKOptions,
) -> IKResult:
    """The path IK proper (see `solve_path`): warm start, restarts, repair, the two checks."""
    n = len(targets)
    lo, hi = _bounds(robot, opts)
    q = np.minimum(np.maximum(q_start, lo), hi)
    spacing = np.linalg.norm(np.diff(targets, axis=0), axis=1)
    turns = np.zeros(max(n - 1, 0))
    if rotations is not None and n > 1:  # rotation angle between consecutive nodes
        cos = (np.einsum("nij,nij->n", rotations[:-1], rotations[1:]) - 1.0) / 2.0
        turns = np.arccos(np.clip(cos, -1.0, 1.0))
    # step_bounds[i]: the largest joint step from node i - 1 to node i (none into node 0).
    step_bounds = [math.inf] + [
        joint_step_bound(opts, float(d), float(a)) for d, a in zip(spacing, turns, strict=True)
    ]
    path = np.empty((n, robot.nq))
    pos_res = np.empty(n)
    rot_res = np.zeros(n)
    iters = np.empty(n, dtype=int)
    for i in range(n):
        rot = None if rotations is None else rotations[i]
        bound = step_bounds[i]
        budget = opts.first_iterations if i == 0 else opts.max_iterations
        goal = None if rot is None else pin.SE3(rot, targets[i])
        q_new, ep, er, k = _solve(
            robot, targets[i], goal, q, opts, budget, lo, hi, robot.rest, opts.posture_gain
        )
        jump = float(np.abs(q_new - q).max())
        if not (_solved(ep, er, opts) and jump <= bound):
            q_new, ep, er, k2, found = _restart(
                robot, targets[i], rot, q, opts, bound, i, (q_new, ep, er)
            )
            k += k2
            jump = float(np.abs(q_new - q).max())
            if jump > bound and i > 1:
                # Only far solutions: reach one by changing the self-motion of the nodes before
                # (spread over several nodes) instead of jumping at this one.
                for q_far, ep_far, er_far in found[: opts.repair_candidates]:
                    fixed, k2 = _repair(
                        robot, targets, rotations, opts, i, q_far, path, step_bounds
                    )
                    k += k2
                    if fixed:
                        for j, (qj, epj, erj, kj) in fixed.items():
                            path[j], pos_res[j], rot_res[j] = qj, epj, erj
                            iters[j] += kj
                        q_new, ep, er = q_far, ep_far, er_far
                        jump = _dist(q_new, path[i - 1])
                        break
        if ep > opts.reach_position or er > opts.reach_rotation:
            raise IKError(
                i,
                f"unreachable: residual {ep * 1000:.3f} mm, {er:.4f} rad after {k} iterations",
                ep,
            )
        if jump > bound:
            raise IKError(
                i,
                f"joint jump of {jump:.3f} rad exceeds the bound {bound:.3f} rad "
                f"for a node {spacing[i - 1] * 1000:.1f} mm from the previous one",
                kind="joint-jump",
            )
        path[i], pos_res[i], rot_res[i], iters[i] = q_new, ep, er, k
        q = q_new
    return IKResult(path, pos_res, rot_res, iters)


def _repair(
    robot: RobotModel,
    targets: np.ndarray,
    rotations: np.ndarray | None,
    opts: IKOptions,
    i: int,
    q_far: np.ndarray,
    path: np.ndarray,
    step_bounds: list[float],
) -> tuple[dict[int, tuple[np.ndarray, float, float, int]], int]:
    """Re-solve nodes i-1, i-2, ... backward from `q_far` (a solution of node i) until they
    rejoin the forward solutions `path`; returns the re-solved nodes (empty: no repair).

    Why: the redundant arm's self-motion drifts along a path; it can lead into a dead end (a
    joint limit ahead) while another point of the same solution set continues. Walking back
    from that point, each node is pulled in the null space toward the forward solution (at
    most half its step bound per node) and must keep every step within the bound; it succeeds
    where the two meet. A solution on another branch never meets it, so a flip stays refused.
    Node 0 is never changed (it is reached from the robot's configuration).
    """
    fixed: dict[int, tuple[np.ndarray, float, float, int]] = {}
    total = 0
    q_next = q_far
    for j in range(i - 1, 0, -1):
        gap = float(np.abs(path[j] - q_next).max())
        gain = min(1.0, 0.5 * step_bounds[j + 1] / max(gap, 1e-12))
        rot = None if rotations is None else rotations[j]
        qj, ep, er, k = solve_one(
            robot, targets[j], q_next, rot, opts, opts.max_iterations, path[j], gain
        )
        total += k
        if not _solved(ep, er, opts) or _dist(qj, q_next) > step_bounds[j + 1]:
            return {}, total
        fixed[j] = (qj, ep, er, k)
        if _dist(qj, path[j - 1]) <= step_bounds[j]:
            return fixed, total
        q_next = qj
    return {}, total


def solve_one(
    robot: RobotModel,
    target: np.ndarray,
    q0: np.ndarray,
    rotation: np.ndarray | None,
    opts: IKOptions,
    max_iterations: int,
    posture: np.ndarray | None = None,
    posture_gain: float | None = None,
) -> tuple[np.ndarray, float, float, int]:
    """One waypoint from `q0`: returns (q, position residual, rotation residual, iterations).

    The first iteration adds one null-space step toward `posture` (default the rest posture)
    with `posture_gain` (default `opts.posture_gain`); joints at a limit that a step pushes
    outward are frozen and the step re-solved for the others, so a limit never stalls it.
    """
    lo, hi = _bounds(robot, opts)
    goal = None if rotation is None else pin.SE3(np.asarray(rotation), np.asarray(target))
    return _solve(
        robot,
        np.asarray(target, dtype=float),
        goal,
        np.asarray(q0, dtype=float),
        opts,
        max_iterations,
        lo,
        hi,
        robot.rest if posture is None else posture,
        opts.posture_gain if posture_gain is None else posture_gain,
    )


def _solve(
    robot: RobotModel,
    target: np.ndarray,
    goal: pin.SE3 | None,
    q0: np.ndarray,
    opts: IKOptions,
    max_iterations: int,
    lo: np.ndarray,
    hi: np.ndarray,
    ref: np.ndarray,
    gain: float,
) -> tuple[np.ndarray, float, float, int]:
    """The iteration of `solve_one`, with its inputs prepared (kept lean: it is the hot path)."""
    model, data, fid = robot.model, robot.data, robot.tool_id
    q = np.minimum(np.maximum(q0, lo), hi)
    m = 3 if goal is None else 6
    diag = slice(None, None, m + 1)  # the diagonal of an m x m matrix, flattened
    ptol, rtol, max_step = opts.position_tol, opts.rotation_tol, opts.max_step
    at_limit = bool(np.any((q <= lo) | (q >= hi)))
    checkpoint = math.inf  # the error 10 iterations ago: too little progress since means a stall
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
        converged = ep <= ptol and er <= rtol
        if (converged and k > 0) or k == max_iterations:
            return q, ep, er, k
        if k % 10 == 0 and k > 0:
            if ep + 0.1 * er > 0.7 * checkpoint:
                return q, ep, er, k  # stalled (a limit, a local minimum)
            checkpoint = ep + 0.1 * er
        if goal is None:
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        else:
            # d log6(oMf^-1 goal) = -Jlog6(iMd^-1) J_local dq, so the step solves J dq = err.
            J = pin.Jlog6(iMd.inverse()) @ pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
        lam = _damping(err, opts)
        A = J @ J.T
        A.flat[diag] += lam
        dq = J.T @ _spd_solve(A, err)
        free = None
        if at_limit:
            at_lo, at_hi = q <= lo, q >= hi
            blocked = (at_lo & (dq < 0.0)) | (at_hi & (dq > 0.0))
            if blocked.any():
                # Freeze the joints pushed outward at their limit; re-solve for the others.
                free = np.ones(len(q), dtype=bool)
                while blocked.any() and free.sum() > blocked.sum():
                    free &= ~blocked
                    Jf = J[:, free]
                    A = Jf @ Jf.T
                    A.flat[diag] += lam
                    dq = np.zeros_like(q)
                    dq[free] = Jf.T @ _spd_solve(A, err)
                    blocked = (at_lo & (dq < 0.0)) | (at_hi & (dq > 0.0))
        if k == 0:
            if gain > 0.0:
                # One posture step per waypoint, in the exact null space of the task Jacobian
                # (of the free joints when some are frozen at a limit).
                step = gain * (ref - q)
                if free is None:
                    dq = dq + step - null_space_part(J, step)
                else:
                    dq[free] += step[free] - null_space_part(J[:, free], step[free])
            elif converged:
                return q, ep, er, 0
        norm = float(np.abs(dq).max())
        if norm > max_step:
            dq *= max_step / norm
        q = q + dq
        below, above = q <= lo, q >= hi
        at_limit = bool(below.any() or above.any())
        if at_limit:
            q = np.minimum(np.maximum(q, lo), hi)
    return q, ep, er, max_iterations  # pragma: no cover (the loop always returns)


def _spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve `A x = b` for a small symmetric positive definite `A` (Cholesky, else LU).

    Why: numpy's general solver costs more than the rest of an IK iteration for a 6x6 system.
    """
    if _LLT is not None:
        llt = _LLT(A)
        if llt.info() == _Info.Success:
            return llt.solve(b)
    return np.linalg.solve(A, b)


def null_space_part(J: np.ndarray, x: np.ndarray) -> np.ndarray:
    """`pinv(J) @ J @ x`: the part of `x` (shape (n,)) that moves the task (J: (m, n)).

    `x - null_space_part(J, x)` is the exact null-space projection (I - pinv(J) J) x. For a
    well-conditioned J this is `J^T (J J^T)^-1 J x` (one small solve); near a singularity it
    falls back to the SVD pseudo-inverse, which drops the singular directions.
    """
    y = J @ x
    try:
        z = _spd_solve(J @ J.T, y)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(J) @ y
    if not float(np.abs(z).max()) <= 1e6 * (float(np.abs(y).max()) + 1.0):  # also NaN
        return np.linalg.pinv(J) @ y
    return J.T @ z


def _restart(
    robot: RobotModel,
    target: np.ndarray,
    rotation: np.ndarray | None,
    q_prev: np.ndarray,
    opts: IKOptions,
    bound: float,
    index: int,
    warm: tuple[np.ndarray, float, float],
) -> tuple[np.ndarray, float, float, int, list[tuple[np.ndarray, float, float]]]:
    """Retry one waypoint from seeded restarts; keep the solution closest to `q_prev`.

    Seeds come in groups (perturbations of `q_prev`, the rest posture, random configurations);
    after each group the search ends if a solution within `bound` of `q_prev` was found. A
    solved seed is first pulled along its self-motion toward `q_prev` (continuous joints also
    shifted by 2 pi toward it), so a far seed still yields the nearest point of its branch.
    Returns the warm-start result `warm` (and its best residual) when nothing better is found,
    and every solution found (nearest first) for `_repair`.
    """
    lo, hi = _bounds(robot, opts)
    rng = np.random.default_rng([opts.seed, index])
    nq = len(q_prev)
    groups: list[list[np.ndarray]] = [
        [
            q_prev + s * rng.normal(size=nq)
            for s in opts.restart_perturbations
            for _ in range(opts.restart_per_scale)
        ],
        [robot.rest.copy()],
    ]
    wide = (hi - lo) > 2 * np.pi
    randoms = []
    for _ in range(opts.restart_random):
        r = rng.uniform(lo, hi)
        r[wide] = q_prev[wide] + rng.uniform(-np.pi, np.pi, size=int(wide.sum()))
        randoms.append(r)
    groups.append(randoms)
    best_solved: tuple[float, np.ndarray, float, float] | None = None
    solved: list[tuple[float, np.ndarray, float, float]] = []
    q_w, ep_w, er_w = warm
    if _solved(ep_w, er_w, opts):
        best_solved = (_dist(q_w, q_prev), q_w, ep_w, er_w)
        solved.append(best_solved)
    best_unsolved = (_badness(ep_w, er_w, opts), q_w, ep_w, er_w)
    total = 0
    for group in groups:
        for seed in group:
            seed = _unwrap_toward(np.clip(seed, lo, hi), q_prev, lo, hi)
            q, ep, er, k = solve_one(
                robot, target, seed, rotation, opts, opts.restart_iterations, posture=q_prev
            )
            total += k
            if not _solved(ep, er, opts):
                bad = _badness(ep, er, opts)
                if bad < best_unsolved[0]:
                    best_unsolved = (bad, q, ep, er)
                continue
            q = _unwrap_toward(q, q_prev, lo, hi)
            if _dist(q, q_prev) > 0.5 * bound:
                q, ep, er, k = _pull_toward(robot, target, rotation, q, q_prev, opts)
                total += k
                if not _solved(ep, er, opts):
                    continue
            d = _dist(q, q_prev)
            solved.append((d, q, ep, er))
            if best_solved is None or d < best_solved[0]:
                best_solved = (d, q, ep, er)
        if best_solved is not None and best_solved[0] <= bound:
            break
    if best_solved is not None:
        _, q, ep, er = best_solved
    else:
        _, q, ep, er = best_unsolved
    solved.sort(key=lambda c: c[0])
    return q, ep, er, total, [c[1:] for c in solved]


def _pull_toward(
    robot: RobotModel,
    target: np.ndarray,
    rotation: np.ndarray | None,
    q: np.ndarray,
    q_ref: np.ndarray,
    opts: IKOptions,
    rounds: int = 30,
) -> tuple[np.ndarray, float, float, int]:
    """Move a solved `q` along its self-motion (null space) toward `q_ref`, re-solving the task.

    Why: a restart from a far seed lands anywhere on the redundant arm's solution manifold;
    the point nearest the previous solution keeps the joint path continuous.
    """
    total = 0
    ep = er = 0.0
    for _ in range(rounds):
        q_next, ep, er, k = solve_one(
            robot, target, q, rotation, opts, opts.max_iterations, posture=q_ref, posture_gain=1.0
        )
        total += k
        moved = float(np.max(np.abs(q_next - q)))
        q = q_next
        if moved < 1e-4 or not _solved(ep, er, opts):
            break
    return q, ep, er, total


def _solved(ep: float, er: float, opts: IKOptions) -> bool:
    """True when both residuals are within the tolerances."""
    return ep <= opts.position_tol and er <= opts.rotation_tol


def _badness(ep: float, er: float, opts: IKOptions) -> float:
    """Residual relative to the reach thresholds (below 1: acceptable), to rank failures."""
    return max(ep / opts.reach_position, er / opts.reach_rotation)


def _dist(a: np.ndarray, b: np.ndarray) -> float:
    """Largest joint difference (rad): the measure the jump bound applies to."""
    return float(np.max(np.abs(a - b)))


def _unwrap_toward(q: np.ndarray, ref: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Shift joints by multiples of 2 pi toward `ref` where the limits allow (same pose)."""
    shift = np.round((ref - q) / (2 * np.pi)) * (2 * np.pi)
    moved = q + shift
    ok = (moved >= lo) & (moved <= hi)
    return np.where(ok, moved, q)


def _damping(err: np.ndarray, opts: IKOptions) -> float:
    """Levenberg-Marquardt damping (Sugihara): proportional to the squared task error.

    Large far from the goal (stable steps), tiny close to it (fast final convergence even next
    to a singularity such as the straight-up pose, where a fixed damping stalls).
    """
    return opts.damping * float(err @ err) + 1e-10


def _bounds(robot: RobotModel, opts: IKOptions) -> tuple[np.ndarray, np.ndarray]:
    """Joint range the iterates are kept in: URDF limits shrunk by the margin."""
    return robot.limits.lower + opts.limit_margin, robot.limits.upper - opts.limit_margin
