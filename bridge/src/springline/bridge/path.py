"""The joint path that keeps the tool on a Cartesian polyline: IK samples joined by a B-spline.

The polyline is sampled (every node that shapes it, and points between them no farther apart
than `max_spacing`, closer next to sharp corners); each sample is solved by IK, warm-started
from the previous one, and the solutions become the control points of a clamped cubic
B-spline in joint space, parameterised by arc length. The spline is C2 (the time law needs
bounded jerk), starts and ends exactly at the first and last sample, and stays within the
convex hull of its control points, so it cuts a corner by about spacing x angle / 6. Its
forward kinematics is checked on a fine grid against the polyline (and the requested
orientation); where it strays past the tolerance, control points are added there and the
check repeats. The time law then moves along this curve exactly.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline
from scipy.spatial.transform import Rotation, Slerp

from .ik import IKError, IKOptions, solve_path
from .kinematics import BatchFK, rotation_angles
from .model import RobotModel

RotationAt = Callable[[np.ndarray], np.ndarray]
"""Requested tool rotations (m, 3, 3) at polyline arc lengths (m,)."""


class PathError(ValueError):
    """A path that cannot be followed: `kind` (`unreachable`, `path-tolerance`), the node."""

    def __init__(self, kind: str, node: int, detail: str) -> None:
        super().__init__(detail)
        self.kind = kind
        self.node = node
        self.detail = detail


@dataclass(frozen=True)
class PathOptions:
    """Sampling of the polyline and the refinement of the joint spline.

    The spline is refined until its deviation is within `budget` x the tolerance on a grid of
    `grid` points per knot interval (the rest is margin for what a grid can miss).
    """

    max_spacing: float = 0.01
    min_spacing: float = 2e-5
    budget: float = 0.7
    grid: int = 6
    max_rounds: int = 12
    ik_position_tol: float = 1e-8
    ik_rotation_tol: float = 1e-7


class Polyline:
    """A Cartesian polyline (n, 3) with its arc length and nearest-point queries."""

    def __init__(self, points: np.ndarray) -> None:
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        self.points = pts
        self.arc = np.concatenate([[0.0], np.cumsum(step)])
        self.length = float(self.arc[-1])

    def at(self, s: np.ndarray) -> np.ndarray:
        """Points (m, 3) at arc lengths `s` (m,)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        if len(self.points) == 1:
            return np.repeat(self.points, len(s), axis=0)
        i = np.clip(np.searchsorted(self.arc, s, side="right") - 1, 0, len(self.points) - 2)
        seg = self.arc[i + 1] - self.arc[i]
        f = np.where(seg > 0, (s - self.arc[i]) / np.where(seg > 0, seg, 1.0), 0.0)
        return self.points[i] + f[:, None] * (self.points[i + 1] - self.points[i])

    def nearest(
        self, x: np.ndarray, s_hint: np.ndarray, window: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distance of each point of `x` (m, 3) to the polyline within `window` of arc length
        around `s_hint` (m,), and the arc length of the nearest point."""
        a, b = self.points[:-1], self.points[1:]
        if len(a) == 0:
            return np.linalg.norm(x - self.points[0], axis=1), np.zeros(len(x))
        lo = np.clip(np.searchsorted(self.arc[1:], s_hint - window, side="left"), 0, len(a) - 1)
        hi = np.clip(np.searchsorted(self.arc[:-1], s_hint + window, side="right"), lo + 1, len(a))
        width = int((hi - lo).max())
        idx = lo[:, None] + np.arange(width)[None, :]
        valid = idx < hi[:, None]
        idx = np.minimum(idx, len(a) - 1)
        start = a[idx]
        d = b[idx] - start  # (m, w, 3)
        dd = np.einsum("mwk,mwk->mw", d, d)
        rel = x[:, None, :] - start
        f = np.clip(np.einsum("mwk,mwk->mw", rel, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        off = rel - f[..., None] * d
        dist2 = np.where(valid, np.einsum("mwk,mwk->mw", off, off), np.inf)
        k = np.argmin(dist2, axis=1)
        rows = np.arange(len(x))
        seg = idx[rows, k]
        s = self.arc[seg] + f[rows, k] * (self.arc[seg + 1] - self.arc[seg])
        return np.sqrt(dist2[rows, k]), s


def constant_rotation(rotation: np.ndarray) -> RotationAt:
    """The same requested rotation everywhere (`hold`)."""
    r = np.asarray(rotation, dtype=float)
    return lambda s: np.broadcast_to(r, (len(np.atleast_1d(s)), 3, 3))


def slerp_rotations(arc: np.ndarray, quaternions_xyzw: np.ndarray) -> RotationAt:
    """Requested rotations interpolated (slerp) between nodes at arc lengths `arc`."""
    rots = Rotation.from_quat(np.asarray(quaternions_xyzw, dtype=float))
    if len(arc) == 1:
        return constant_rotation(rots[0].as_matrix())
    slerp = Slerp(np.asarray(arc, dtype=float), rots)
    return lambda s: slerp(np.clip(np.atleast_1d(s), arc[0], arc[-1])).as_matrix()


@dataclass(frozen=True)
class JointPath:
    """A joint B-spline over arc length and how closely its tool follows the polyline."""

    spline: BSpline
    polyline: Polyline
    rotation_at: RotationAt | None
    max_deviation: float
    max_rotation: float | None
    max_ik_residual: float
    control_arc: np.ndarray


def sample_arc(poly: Polyline, tolerance: float, opts: PathOptions) -> np.ndarray:
    """Arc lengths of the first control samples.

    Nodes are taken about `max_spacing` apart (every node of a sparse path, a subset of a
    dense one: the samples, not the nodes, set the spline's smoothness), every node that
    turns sharply is kept, long segments are divided evenly, and the samples next to a sharp
    corner come close enough for the spline to cut it by about half the tolerance.
    """
    pts, arc = poly.points, poly.arc
    if poly.length == 0.0:
        return np.array([0.0, 0.0])
    h = opts.max_spacing
    nodes = [0] + [i for i in range(1, len(pts)) if arc[i] > arc[i - 1]]
    turn = {i: _turn(pts, nodes, k) for k, i in enumerate(nodes)}
    sharp = 3.0 * tolerance / h  # a turn the spline at spacing h would cut by > tolerance / 2
    kept = [nodes[0]]
    for k, i in enumerate(nodes[1:-1], start=1):
        nxt = nodes[k + 1]
        if turn[i] > sharp or arc[nxt] - arc[kept[-1]] > h * (1 + 1e-9):
            kept.append(i)
    if kept[-1] != nodes[-1]:
        kept.append(nodes[-1])
    samples: list[float] = []
    for a_node, b_node in itertools.pairwise(kept):
        a, b = float(arc[a_node]), float(arc[b_node])
        ha = min(h, 3.0 * tolerance / turn[a_node]) if turn[a_node] > sharp else 0.0
        hb = min(h, 3.0 * tolerance / turn[b_node]) if turn[b_node] > sharp else 0.0
        ha, hb = min(ha, 0.3 * (b - a)), min(hb, 0.3 * (b - a))
        inner = [a + ha] if ha > 0 else []
        lo, hi = a + ha, b - hb
        count = max(int(np.ceil((hi - lo) / h - 1e-9)), 1)
        inner += np.linspace(lo, hi, count + 1)[1:-1].tolist()
        if hb > 0:
            inner.append(hi)
        samples += [a, *inner]
    samples.append(float(arc[kept[-1]]))
    return np.unique(np.array(samples))


def _turn(pts: np.ndarray, nodes: list[int], k: int) -> float:
    """Turning angle (rad) of the polyline at nodes[k] (0 at both ends)."""
    if k == 0 or k == len(nodes) - 1:
        return 0.0
    u = pts[nodes[k]] - pts[nodes[k - 1]]
    w = pts[nodes[k + 1]] - pts[nodes[k]]
    c = float(u @ w) / (float(np.linalg.norm(u)) * float(np.linalg.norm(w)))
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def clamped_spline(arc: np.ndarray, control: np.ndarray) -> BSpline:
    """Clamped cubic B-spline with control points `control` (m, n) over arc lengths `arc`."""
    m = len(control)
    if m < 4:  # a straight joint segment, raised to degree 3 (4 points on the chord)
        w = np.linspace(0.0, 1.0, 4)[:, None]
        control = control[0] + w * (control[-1] - control[0])
        arc = arc[0] + w[:, 0] * (arc[-1] - arc[0])
        m = 4
    inner = arc[2 : m - 2]
    knots = np.concatenate([[arc[0]] * 4, inner, [arc[-1]] * 4])
    return BSpline(knots, control, 3, extrapolate=False)


def build_joint_path(
    robot: RobotModel,
    fk: BatchFK,
    points: np.ndarray,
    q_start: np.ndarray,
    rotation_at: RotationAt | None,
    tolerance: float,
    rotation_tolerance: float,
    options: PathOptions | None = None,
    node_of: Callable[[float], int] | None = None,
) -> JointPath:
    """The joint spline from `q_start` (the tool at points[0]) along the polyline `points`.

    Raises `PathError` naming the node where IK fails or the tolerance cannot be met.
    `node_of` maps an arc length to the node index reported in refusals.
    """
    opts = options or PathOptions()
    poly = Polyline(points)
    # a refusal names the node nearest (by arc length) where the path fails; an unreachable
    # sample names the node its segment leads to (the one that cannot be reached)
    name = node_of or (lambda s: _nearest_node(poly.arc, s))
    ahead = node_of or (lambda s: min(int(np.searchsorted(poly.arc, s - 1e-12)), len(poly.arc) - 1))
    arc = sample_arc(poly, tolerance, opts)
    if poly.length == 0.0:
        q = np.asarray(q_start, dtype=float)
        spline = clamped_spline(np.array([0.0, 1e-9]), np.vstack([q, q]))
        return JointPath(spline, poly, rotation_at, 0.0, 0.0 if rotation_at else None, 0.0, arc)
    ik_opts = IKOptions(position_tol=opts.ik_position_tol, rotation_tol=opts.ik_rotation_tol)
    targets = poly.at(arc)
    rots = None if rotation_at is None else rotation_at(arc)
    try:
        ik = solve_path(robot, targets[1:], q_start, None if rots is None else rots[1:], ik_opts)
    except IKError as exc:
        s = float(arc[exc.index + 1])
        node = ahead(s)
        raise PathError(
            "unreachable", node, f"node {node}: {exc.reason} (at {s:.4f} m along the path)"
        ) from exc
    control = np.vstack([q_start, ik.joint_path])
    residual = ik.max_residual
    window = 3 * opts.max_spacing + 10 * tolerance
    for _ in range(opts.max_rounds):
        spline = clamped_spline(arc, control)
        dev, rot, grid = _deviation(spline, fk, poly, rotation_at, window, opts.grid)
        bad = (dev > opts.budget * tolerance) | (
            rot > opts.budget * rotation_tolerance if rot is not None else False
        )
        if not np.any(bad):
            return JointPath(
                spline,
                poly,
                rotation_at,
                float(dev.max()),
                None if rot is None else float(rot.max()),
                residual,
                arc,
            )
        arc, control, residual = _refine(
            robot, poly, rotation_at, arc, control, grid[bad], ik_opts, residual, opts, ahead
        )
    worst = int(
        np.argmax(
            dev / tolerance
            if rot is None
            else np.maximum(dev / tolerance, rot / rotation_tolerance)
        )
    )
    node = name(float(grid[worst]))
    what = f"{dev[worst] * 1e3:.3f} mm from the path" + (
        "" if rot is None else f", {np.degrees(rot[worst]):.3f} deg"
    )
    raise PathError(
        "path-tolerance",
        node,
        f"node {node}: the motion cannot keep the tool within {tolerance * 1e3:g} mm of the path "
        f"there ({what} after refinement; a joint flip or a singular pose)",
    )


def _nearest_node(arc: np.ndarray, s: float) -> int:
    """Index of the node whose arc length is nearest to `s`."""
    return int(np.argmin(np.abs(arc - s)))


def _deviation(
    spline: BSpline,
    fk: BatchFK,
    poly: Polyline,
    rotation_at: RotationAt | None,
    window: float,
    per_interval: int,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Tool distance from the polyline (and angle from the requested rotation) on a grid."""
    knots = np.unique(spline.t)
    w = np.linspace(0.0, 1.0, per_interval + 1)[:-1]
    grid = np.append((knots[:-1, None] + np.diff(knots)[:, None] * w).ravel(), knots[-1])
    pos, rot = fk(spline(grid))
    dist, s = poly.nearest(pos, grid, window)
    if rotation_at is None:
        return dist, None, grid
    return dist, rotation_angles(rot, rotation_at(s)), grid


def _refine(
    robot: RobotModel,
    poly: Polyline,
    rotation_at: RotationAt | None,
    arc: np.ndarray,
    control: np.ndarray,
    bad: np.ndarray,
    ik_opts: IKOptions,
    residual: float,
    opts: PathOptions,
    name: Callable[[float], int],
) -> tuple[np.ndarray, np.ndarray, float]:
    """Halve the control spacing around the grid points `bad` (arc lengths), with IK from the
    interpolated neighbours (no posture pull: the new points lie between the old ones)."""
    idx = np.clip(np.searchsorted(arc, bad, side="right") - 1, 0, len(arc) - 2)
    intervals = np.unique(np.concatenate([idx + k for k in (-2, -1, 0, 1, 2)]))
    intervals = intervals[(intervals >= 0) & (intervals < len(arc) - 1)]
    intervals = intervals[np.diff(arc)[intervals] > 2 * opts.min_spacing]
    if len(intervals) == 0:
        return arc, control, residual
    mid = 0.5 * (arc[intervals] + arc[intervals + 1])
    seeds = 0.5 * (control[intervals] + control[intervals + 1])
    targets = poly.at(mid)
    rots = None if rotation_at is None else rotation_at(mid)
    no_posture = IKOptions(
        position_tol=ik_opts.position_tol, rotation_tol=ik_opts.rotation_tol, posture_gain=0.0
    )
    new = np.empty_like(seeds)
    for k in range(len(mid)):
        try:
            one = solve_path(
                robot,
                targets[k : k + 1],
                seeds[k],
                None if rots is None else rots[k : k + 1],
                no_posture,
            )
        except IKError as exc:
            node = name(float(mid[k]))
            raise PathError("unreachable", node, f"node {node}: {exc.reason}") from exc
        new[k] = one.joint_path[0]
        residual = max(residual, one.max_residual)
    order = np.argsort(np.concatenate([arc, mid]), kind="stable")
    return np.concatenate([arc, mid])[order], np.vstack([control, new])[order], residual
