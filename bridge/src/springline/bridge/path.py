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
from .paths import simplify

NARROW = 0.004
"""Arc length (m) first searched around a point's path parameter for its nearest path point:
the spline's parameter is the arc length to within its corner cuts."""

RotationAt = Callable[[np.ndarray], np.ndarray]
"""Requested tool rotations (m, 3, 3) at polyline arc lengths (m,)."""


class PathError(ValueError):
    """A path that cannot be followed: `kind` (`unreachable`, `joint-jump`, `path-tolerance`),
    the node."""

    def __init__(self, kind: str, node: int, detail: str) -> None:
        super().__init__(detail)
        self.kind = kind
        self.node = node
        self.detail = detail


@dataclass(frozen=True)
class PathOptions:
    """Sampling of the polyline and the refinement of the joint spline.

    The spline is refined until its deviation is within `budget` x the tolerance on a grid of
    `grid` points per knot interval (the rest is margin for what a grid can miss); samples
    are at most `max_spacing` apart, and a sharp corner is first cut by about `corner_cut` of
    the tolerance (a wider, faster turn the closer it is to the budget). IK solves each sample
    to `ik_position_tol` / `ik_rotation_tol`, with `posture_gain` toward the rest posture.
    """

    max_spacing: float = 0.01
    min_spacing: float = 2e-5
    budget: float = 0.8
    grid: int = 6
    max_rounds: int = 12
    ik_position_tol: float = 1e-8
    ik_rotation_tol: float = 1e-7
    posture_gain: float = 0.0
    corner_cut: float = 0.8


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
        self, x: np.ndarray, s_hint: np.ndarray, window: float, wide: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distance of each point of `x` (m, 3) to the polyline within `window` of arc length
        around `s_hint` (m,), and the arc length of the nearest point.

        With `wide`, points farther than `window` / 4 from what the narrow window found are
        searched again within `wide` (a narrow window is cheap on a dense polyline; the few
        points it could misjudge get the wide one)."""
        dist, s = self._nearest(x, s_hint, window)
        if wide is not None:
            again = np.flatnonzero(dist > 0.25 * window)
            if len(again):
                dist[again], s[again] = self._nearest(x[again], s_hint[again], wide)
        return dist, s

    def _nearest(
        self, x: np.ndarray, s_hint: np.ndarray, window: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """`nearest` within one window."""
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


def sample_arc(poly: Polyline, tolerance: float, opts: PathOptions) -> np.ndarray:
    """Arc lengths of the first control samples: evenly spaced, at most `max_spacing` apart.

    The polyline is first simplified (Douglas-Peucker within a fifth of the tolerance); a
    vertex of the simplified line that turns more than the spline could cut at full spacing
    is kept as a sample, and the samples next to it come close enough (growing back to full
    spacing by a factor 1.5 a step) for the spline to cut it by about `corner_cut` of the tolerance.
    Elsewhere the samples are evenly spaced whatever the nodes' density: even spacing keeps
    the spline's third derivative (and so the jerk) low.
    """
    if poly.length == 0.0:
        return np.array([0.0, 0.0])
    h = opts.max_spacing
    keep = simplify(poly.points, 0.2 * tolerance)
    keep = np.array(
        [k for i, k in enumerate(keep) if i == 0 or poly.arc[k] > poly.arc[keep[i - 1]]]
    )
    if len(keep) == 1:
        keep = np.array([0, len(poly.points) - 1])
    turn = np.array([_turn(poly.points, list(keep), k) for k in range(len(keep))])
    # the spline cuts a vertex with neighbours h away by about h x turn / 6
    near = np.where(turn > 0, 6 * opts.corner_cut * tolerance / np.maximum(turn, 1e-300), np.inf)
    sharp = near < h
    breaks = [k for k in range(len(keep)) if k in (0, len(keep) - 1) or sharp[k]]
    samples: list[float] = []
    for k0, k1 in itertools.pairwise(breaks):
        a, b = float(poly.arc[keep[k0]]), float(poly.arc[keep[k1]])
        ha = float(near[k0]) if sharp[k0] else h
        hb = float(near[k1]) if sharp[k1] else h
        samples += _graded(a, b, ha, hb, h)
    samples.append(float(poly.arc[keep[breaks[-1]]]))
    return np.unique(np.array(samples))


def _graded(a: float, b: float, ha: float, hb: float, h: float) -> list[float]:
    """Samples from a (included) to b (excluded): first step ha, last step hb, growing by 1.5
    a step toward h and even in the middle."""
    left, right = [], []
    x, step = a, ha
    y, back = b, hb
    while step < h and y - x > 2.5 * max(step, back):
        left.append(x)
        x += step
        step *= 1.5
        if back < h and y - x > 2.5 * back:
            y -= back
            right.append(y)
            back *= 1.5
    count = max(int(np.ceil((y - x) / h - 1e-9)), 1)
    middle = np.linspace(x, y, count + 1)[:-1].tolist()
    return left + middle + right[::-1]


def _turn(pts: np.ndarray, nodes: list[int], k: int) -> float:
    """Turning angle (rad) of the polyline at nodes[k] (0 at both ends)."""
    if k == 0 or k == len(nodes) - 1:
        return 0.0
    u = pts[nodes[k]] - pts[nodes[k - 1]]
    w = pts[nodes[k + 1]] - pts[nodes[k]]
    c = float(u @ w) / (float(np.linalg.norm(u)) * float(np.linalg.norm(w)))
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def greville(breaks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Knot vector of a clamped cubic B-spline with interior knots at `breaks[1:-1]`, and the
    arc lengths of its control points: the Greville abscissae (the mean of three knots).

    Control points placed there make the spline reproduce a straight line exactly, at unit
    speed in arc length, up to both ends (no curvature spike at the clamped ends)."""
    knots = np.concatenate([[breaks[0]] * 3, breaks, [breaks[-1]] * 3])
    arc = (knots[1:-3] + knots[2:-2] + knots[3:-1]) / 3.0
    return knots, arc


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
    q_start = np.asarray(q_start, dtype=float)
    if poly.length == 0.0:
        breaks = np.array([0.0, 1e-9])
        knots, arc = greville(breaks)
        spline = BSpline(knots, np.repeat(q_start[None], len(arc), axis=0), 3, extrapolate=False)
        return JointPath(spline, poly, rotation_at, 0.0, 0.0 if rotation_at else None, 0.0)
    ik_opts = IKOptions(
        position_tol=opts.ik_position_tol,
        rotation_tol=opts.ik_rotation_tol,
        posture_gain=opts.posture_gain,
    )
    breaks = sample_arc(poly, tolerance, opts)
    knots, arc = greville(breaks)
    targets = poly.at(arc)
    rots = None if rotation_at is None else rotation_at(arc)
    try:
        ik = solve_path(robot, targets[1:], q_start, None if rots is None else rots[1:], ik_opts)
    except IKError as exc:
        s = float(arc[exc.index + 1])
        node = ahead(s)
        raise PathError(
            exc.kind, node, f"node {node}: {exc.reason} (at {s:.4f} m along the path)"
        ) from exc
    control = np.vstack([q_start, ik.joint_path])
    residual = ik.max_residual
    window = 3 * opts.max_spacing + 10 * tolerance
    for _ in range(opts.max_rounds + 1):
        spline = BSpline(knots, control, 3, extrapolate=False)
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
            )
        refined = _refine(robot, poly, rotation_at, spline, breaks, grid[bad], ik_opts, opts, ahead)
        if refined is None:
            break
        breaks, knots, arc, control, res = refined
        residual = max(residual, res)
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
    dist, s = poly.nearest(pos, grid, NARROW, window)
    if rotation_at is None:
        return dist, None, grid
    return dist, rotation_angles(rot, rotation_at(s)), grid


def _refine(
    robot: RobotModel,
    poly: Polyline,
    rotation_at: RotationAt | None,
    spline: BSpline,
    breaks: np.ndarray,
    bad: np.ndarray,
    ik_opts: IKOptions,
    opts: PathOptions,
    name: Callable[[float], int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float] | None:
    """Halve the knot intervals around the grid points `bad` (arc lengths); the control
    points move to the new Greville abscissae, each solved by IK from the old spline there
    (no posture pull: the new solution stays on the old branch). None when nothing is left
    to halve."""
    idx = np.clip(np.searchsorted(breaks, bad, side="right") - 1, 0, len(breaks) - 2)
    intervals = np.unique(np.concatenate([idx + k for k in (-2, -1, 0, 1, 2)]))
    intervals = intervals[(intervals >= 0) & (intervals < len(breaks) - 1)]
    intervals = intervals[np.diff(breaks)[intervals] > 2 * opts.min_spacing]
    if len(intervals) == 0:
        return None
    breaks = np.union1d(breaks, 0.5 * (breaks[intervals] + breaks[intervals + 1]))
    knots, arc = greville(breaks)
    seeds = spline(arc)
    seeds[0] = spline(arc[0])
    targets = poly.at(arc)
    rots = None if rotation_at is None else rotation_at(arc)
    no_posture = IKOptions(
        position_tol=ik_opts.position_tol, rotation_tol=ik_opts.rotation_tol, posture_gain=0.0
    )
    control = np.empty_like(seeds)
    control[0] = seeds[0]
    residual = 0.0
    for k in range(1, len(arc)):
        try:
            one = solve_path(
                robot,
                targets[k : k + 1],
                seeds[k],
                None if rots is None else rots[k : k + 1],
                no_posture,
            )
        except IKError as exc:
            node = name(float(arc[k]))
            raise PathError(exc.kind, node, f"node {node}: {exc.reason}") from exc
        control[k] = one.joint_path[0]
        residual = max(residual, one.max_residual)
    return breaks, knots, arc, control, residual
