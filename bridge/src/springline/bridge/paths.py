"""Cartesian path utilities: reducing a dense recorded path to the nodes that shape it."""

from __future__ import annotations

import itertools

import numpy as np


def douglas_peucker(points: np.ndarray, count: int) -> np.ndarray:
    """Indices (sorted, first and last included) of `count` nodes of `points` (shape (n, d)).

    Greedy Douglas-Peucker: repeatedly keep the point farthest from the polyline through the
    nodes kept so far, until `count` are kept (the reduction the paper applies to its
    demonstrations).
    """
    pts = np.asarray(points, dtype=float)
    n = len(pts)
    if count >= n:
        return np.arange(n)
    if count < 2:
        raise ValueError("count must be at least 2")
    keep = [0, n - 1]
    while len(keep) < count:
        keep.sort()
        best, best_i = -1.0, -1
        for a, b in itertools.pairwise(keep):
            if b - a < 2:
                continue
            seg = pts[a + 1 : b]
            d = _distance_to_segment(seg, pts[a], pts[b])
            i = int(np.argmax(d))
            if d[i] > best:
                best, best_i = float(d[i]), a + 1 + i
        if best_i < 0:
            break
        keep.append(best_i)
    return np.array(sorted(keep))


def _distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each row of `p` to the segment [a, b]."""
    d = b - a
    dd = float(d @ d)
    s = np.zeros(len(p)) if dd == 0.0 else np.clip((p - a) @ d / dd, 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * d), axis=1)


def simplify(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices (sorted, first and last included) of the nodes of `points` (shape (n, d)) that
    keep the polyline within `tolerance` of every dropped node (Douglas-Peucker by distance:
    split at the farthest point while it is farther than the tolerance)."""
    pts = np.asarray(points, dtype=float)
    n = len(pts)
    if n <= 2:
        return np.arange(n)
    keep = {0, n - 1}
    stack = [(0, n - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        d = _distance_to_segment(pts[a + 1 : b], pts[a], pts[b])
        i = int(np.argmax(d))
        if d[i] > tolerance:
            keep.add(a + 1 + i)
            stack += [(a, a + 1 + i), (a + 1 + i, b)]
    return np.array(sorted(keep))
