"""Cartesian path utilities: the nodes of a dense path that keep it within a tolerance.

The paper's reduction of a recording to a fixed number of nodes is
`springline.engine.examples.douglas_peucker` (distances to the chord line, as the authors'
code); `simplify` here is by tolerance, with distances to the segment, for sampling a path.
"""

from __future__ import annotations

import numpy as np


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
