"""Obstacle geometry over the obstacle dims: L1 distances, polyline clearance, half-spaces.

Every function takes points already restricted to the obstacle dims (shape (..., k)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Box:
    """Axis-aligned box lo <= p <= hi (arrays of shape (k,))."""

    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True)
class Sphere:
    """Euclidean ball ||p - c|| <= radius."""

    center: np.ndarray
    radius: float


Shape = Box | Sphere


def bounding_box(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """The shape's axis-aligned bounding box (lo, hi)."""
    if isinstance(shape, Box):
        return shape.lo, shape.hi
    return shape.center - shape.radius, shape.center + shape.radius


def l1_distance(shape: Shape, p: np.ndarray) -> np.ndarray:
    """min over q in the shape of ||p - q||_1, for points p of shape (n, k); 0 inside."""
    if isinstance(shape, Box):
        return np.maximum(0.0, np.maximum(shape.lo - p, p - shape.hi)).sum(axis=1)
    return _l1_to_ball(p - shape.center, shape.radius)


def _l1_to_ball(v: np.ndarray, radius: float) -> np.ndarray:
    """L1 distance from points v (n, k), relative to the centre, to the Euclidean ball.

    The L1 ball of radius D around v meets the Euclidean ball iff the Euclidean distance
    from the centre to it is <= radius; that distance is ||min(|v|, theta)||_2 where theta
    is the soft threshold with sum(max(|v| - theta, 0)) = D. So solve
    ||min(|v|, theta)||_2 = radius for theta (piecewise, on the sorted |v|), then
    D = sum(max(|v| - theta, 0)); D = 0 inside the ball.
    """
    a = np.sort(np.abs(v), axis=1)
    n, k = a.shape
    prefix = np.concatenate([np.zeros((n, 1)), np.cumsum(a**2, axis=1)[:, :-1]], axis=1)
    theta2 = (radius**2 - prefix) / (k - np.arange(k))[None, :]
    below = np.concatenate([np.zeros((n, 1)), a[:, :-1]], axis=1)
    valid = (theta2 >= 0) & (below**2 <= theta2 * (1 + 1e-12)) & (theta2 <= a**2 * (1 + 1e-12))
    m = np.argmax(valid, axis=1)
    theta = np.sqrt(np.maximum(theta2[np.arange(n), m], 0.0))
    d = np.maximum(a - theta[:, None], 0.0).sum(axis=1)
    inside = (a**2).sum(axis=1) <= radius**2
    return np.where(inside | ~valid.any(axis=1), 0.0, d)


def segment_closest(shape: Shape, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments p->q (n, k) to the shape: (on segment, on shape)."""
    v = q - p
    if isinstance(shape, Sphere):
        vv = np.maximum((v**2).sum(axis=1), 1e-300)
        t = np.clip(((shape.center - p) * v).sum(axis=1) / vv, 0.0, 1.0)
        s = p + t[:, None] * v
        d = s - shape.center
        norm = np.sqrt((d**2).sum(axis=1))
        scale = np.where(norm > 0, shape.radius / np.maximum(norm, 1e-300), 0.0)
        on_shape = np.where((norm > shape.radius)[:, None], shape.center + d * scale[:, None], s)
        return s, on_shape

    t = _box_closest_t(shape, p, v)
    s = p + t[:, None] * v
    return s, np.clip(s, shape.lo, shape.hi)


def _box_closest_t(box: Box, p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Exact t in [0, 1] minimising the squared distance from p + t v to the box.

    That distance is a convex piecewise quadratic in t whose pieces change where a
    coordinate crosses a face plane; on each piece its minimiser is closed-form, so the
    minimum over all pieces (and their ends) is exact.
    """
    n = len(p)
    with np.errstate(divide="ignore", invalid="ignore"):
        cuts = np.concatenate([(box.lo - p) / v, (box.hi - p) / v], axis=1)
    cuts = np.where(np.isfinite(cuts), np.clip(cuts, 0.0, 1.0), 0.0)
    ends = np.sort(np.concatenate([np.zeros((n, 1)), cuts, np.ones((n, 1))], axis=1), axis=1)
    mid = 0.5 * (ends[:, :-1] + ends[:, 1:])  # (n, pieces)
    pts = p[:, None, :] + mid[:, :, None] * v[:, None, :]
    target = np.clip(pts, box.lo, box.hi)  # the face each outside coordinate is pulled to
    outside = pts != target
    vv = np.where(outside, v[:, None, :] ** 2, 0.0).sum(axis=2)
    pv = np.where(outside, v[:, None, :] * (p[:, None, :] - target), 0.0).sum(axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        star = np.where(vv > 0, -pv / vv, mid)
    star = np.clip(star, ends[:, :-1], ends[:, 1:])
    cand = np.concatenate([ends, star], axis=1)
    pc = p[:, None, :] + cand[:, :, None] * v[:, None, :]
    d2 = ((pc - np.clip(pc, box.lo, box.hi)) ** 2).sum(axis=2)
    return cand[np.arange(n), np.argmin(d2, axis=1)]


def segment_distance(shape: Shape, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Euclidean distance from each segment p->q (n, k) to the shape (0 when touching)."""
    s, c = segment_closest(shape, p, q)
    return np.sqrt(((s - c) ** 2).sum(axis=1))


def polyline_clearance(shapes: list[Shape], x: np.ndarray) -> float:
    """Smallest distance from the polyline x (N, k) to any shape, segments included.

    Exact on the segments that can hold the minimum: a segment's distance lies between
    that of its bounding box to the shape's (below) and that of its nearer end (above),
    so only segments whose lower bound is within the best upper bound are measured."""
    if len(x) < 2:
        return np.inf if len(x) == 0 else min(point_distance(s, x).min() for s in shapes)
    p, q = x[:-1], x[1:]
    seg_lo, seg_hi = np.minimum(p, q), np.maximum(p, q)
    best = np.inf
    for shape in shapes:
        lo, hi = bounding_box(shape)
        gap = np.maximum(0.0, np.maximum(lo - seg_hi, seg_lo - hi))
        below = np.sqrt((gap**2).sum(axis=1))
        ends = point_distance(shape, x)
        above = np.minimum(ends[:-1], ends[1:])
        bound = min(float(above.min()), best)
        near = np.flatnonzero(below <= bound * (1.0 + 1e-9) + 1e-12)  # rounding of the bounds
        if len(near):
            best = min(best, float(segment_distance(shape, p[near], q[near]).min()))
    return best


def point_distance(shape: Shape, p: np.ndarray) -> np.ndarray:
    """Euclidean distance from points p (n, k) to the shape (0 inside)."""
    if isinstance(shape, Box):
        return np.sqrt(((p - np.clip(p, shape.lo, shape.hi)) ** 2).sum(axis=1))
    return np.maximum(np.sqrt(((p - shape.center) ** 2).sum(axis=1)) - shape.radius, 0.0)


def separating_halfspace(shape: Shape, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, float]:
    """Half-space h.x >= g (unit h) holding segment p->q and excluding the open shape.

    Its boundary is tangent to the shape at the shape's point nearest the segment: the
    shape lies in h.x <= g, the segment in h.x >= g + distance. Raises ValueError when the
    segment touches or enters the shape (no separating half-space then).
    """
    s, c = segment_closest(shape, p[None, :], q[None, :])
    n = s[0] - c[0]
    dist = float(np.sqrt((n**2).sum()))
    if dist <= 0.0:
        raise ValueError("segment meets the obstacle")
    h = n / dist
    return h, float(h @ c[0])


def segment_penetrates(shape: Shape, p: np.ndarray, q: np.ndarray, tol: float) -> np.ndarray:
    """True for each segment p->q (n, k) that enters the shape deeper than `tol` (exact).

    Boxes by slab clipping against the box shrunk by tol; spheres by the distance from the
    centre to the segment.
    """
    v = q - p
    if isinstance(shape, Sphere):
        s, _ = segment_closest(shape, p, q)
        return np.sqrt(((s - shape.center) ** 2).sum(axis=1)) < shape.radius - tol
    lo = shape.lo + tol
    hi = shape.hi - tol
    t0 = np.zeros(len(p))
    t1 = np.ones(len(p))
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - p) / v
        tb = (hi - p) / v
    moving = v != 0
    enter = np.where(moving, np.minimum(ta, tb), -np.inf)
    leave = np.where(moving, np.maximum(ta, tb), np.inf)
    # a coordinate that does not move must already lie strictly inside its slab
    still_ok = np.where(moving, True, (p > lo) & (p < hi)).all(axis=1)
    t0 = np.maximum(t0, enter.max(axis=1))
    t1 = np.minimum(t1, leave.min(axis=1))
    return still_ok & (t1 > t0) & np.all(lo < hi)
