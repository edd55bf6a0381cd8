"""Put d-dimensional rows, constraint balls and obstacles into viser's 3-D scene.

1-D problems are drawn as value against node position (x = s * span, y = value), 2-D
problems in the z = 0 plane, 3-D as they are, higher dimensions by their first three.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from springline.schemas import BoxObstacle, PointConstraint, Problem, SphereObstacle


@dataclass(frozen=True)
class Embedding:
    """How rows of a problem of dimension `dim` become scene points (N, 3)."""

    dim: int
    span: float
    """Length of the node axis of a 1-D problem (the value range, so the plot is square)."""

    def rows(self, rows: np.ndarray, s: np.ndarray | None = None) -> np.ndarray:
        """Scene points of `rows` (n, d); `s` in [0, 1] places 1-D rows along x."""
        rows = np.atleast_2d(np.asarray(rows, dtype=float))
        out = np.zeros((len(rows), 3))
        if self.dim == 1:
            if s is None:
                s = np.linspace(0.0, 1.0, len(rows)) if len(rows) > 1 else np.zeros(1)
            out[:, 0] = np.asarray(s) * self.span
            out[:, 1] = rows[:, 0]
        else:
            k = min(self.dim, 3)
            out[:, :k] = rows[:, :k]
        return out

    def axes(self, dims: list[int]) -> list[int]:
        """Scene axes (0..2) that the problem dimensions `dims` are drawn on."""
        if self.dim == 1:
            return [1] if 0 in dims else []
        return [j for j in dims if j < 3]


def embedding(problem: Problem) -> Embedding:
    """The embedding of `problem`, scaled from its demonstrations."""
    pts = np.vstack([np.asarray(d.points, dtype=float) for d in problem.demonstrations])
    span = float(np.ptp(pts[:, 0])) if problem.dim == 1 else 1.0
    return Embedding(problem.dim, span if span > 0 else 1.0)


def node_s(problem: Problem) -> np.ndarray:
    """Position s in [0, 1] of every node along the chain (the association's s)."""
    return np.linspace(0.0, 1.0, problem.n_nodes)


def demo_s(times: list[float] | None, m: int) -> np.ndarray:
    """Position s in [0, 1] of every sample of a demonstration (by time when given)."""
    if times is not None:
        t = np.asarray(times, dtype=float)
        return (t - t[0]) / (t[-1] - t[0])
    return np.linspace(0.0, 1.0, m)


def scene_scale(points: np.ndarray) -> float:
    """Size of the scene: the largest extent of `points` (n, 3), at least a small number."""
    ext = float(np.max(np.ptp(points, axis=0))) if len(points) > 1 else 0.0
    return ext if ext > 0 else 1.0


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """Line segments (n - 1, 2, 3) joining consecutive points (n, 3)."""
    return np.stack([points[:-1], points[1:]], axis=1)


def ball_mesh(radius: float, axes: list[int], norm: str = "l1") -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of the unit-norm ball of `radius` about the origin over the scene
    `axes`: an octahedron (L1, 3 axes), a diamond (L1, 2 axes), a cube or square (L-inf),
    a segment drawn as a thin diamond (1 axis). Flat shapes are one double-sided layer."""
    if norm == "linf":
        return _box_mesh(radius, axes)
    vertices: list[np.ndarray] = []
    for a in axes:
        for sign in (1.0, -1.0):
            v = np.zeros(3)
            v[a] = sign * radius
            vertices.append(v)
    if len(axes) == 1:
        # A segment: widen it a little across the next axis so it has area.
        other = (axes[0] + 1) % 3 if axes[0] != 1 else 0
        for sign in (1.0, -1.0):
            v = np.zeros(3)
            v[other] = sign * radius * 0.25
            vertices.append(v)
        return np.array(vertices), np.array([[0, 2, 1], [0, 1, 3]])
    if len(axes) == 2:
        return np.array(vertices), np.array([[0, 2, 1], [0, 1, 3]])
    # Octahedron: vertices +x -x +y -y +z -z; one face per octant.
    faces = []
    for ix in (0, 1):
        for iy in (2, 3):
            for iz in (4, 5):
                face = [ix, iy, iz]
                # Outward orientation: flip when the octant's sign product is negative.
                if (ix == 1) ^ (iy == 3) ^ (iz == 5):
                    face = [ix, iz, iy]
                faces.append(face)
    return np.array(vertices), np.array(faces)


def _box_mesh(radius: float, axes: list[int]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.zeros(3), np.zeros(3)
    for a in axes:
        lo[a], hi[a] = -radius, radius
    corners = np.array(
        [[(hi if (i >> k) & 1 else lo)[k] for k in range(3)] for i in range(8)], dtype=float
    )
    faces = np.array(
        [
            [0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6],
            [0, 1, 4], [1, 5, 4], [2, 6, 3], [3, 6, 7],
            [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5],
        ]
    )  # fmt: skip
    return corners, faces


def constraint_center(emb: Embedding, problem: Problem, c: PointConstraint) -> np.ndarray:
    """Scene position of a constraint's centre (1-D: at its node's s)."""
    s = node_s(problem)[problem.node_index(c.node)]
    return emb.rows(np.asarray([c.center]), np.asarray([s]))[0]


def obstacle_box(
    emb: Embedding, problem: Problem, o: BoxObstacle | SphereObstacle, extent: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Scene centre and size of an obstacle's box (a sphere's bounding box). Scene axes the
    obstacle does not act in (a prism over them) span `extent` (lower and upper corner)."""
    lo, hi = extent[0].copy(), extent[1].copy()
    acting = emb.axes(problem.obstacle_dim_list)
    if isinstance(o, BoxObstacle):
        omin, omax = np.asarray(o.min, dtype=float), np.asarray(o.max, dtype=float)
    else:
        c = np.asarray(o.center, dtype=float)
        omin, omax = c - o.radius, c + o.radius
    scene_min, scene_max = emb.rows(omin[None])[0], emb.rows(omax[None])[0]
    for a in acting:
        lo[a], hi[a] = scene_min[a], scene_max[a]
    return (lo + hi) / 2, hi - lo
