"""Builders for the paper's experiments, with the paper's parameters."""

from __future__ import annotations

import numpy as np

from springline.schemas import Problem

from .data import recording


def douglas_peucker(points: np.ndarray, n: int) -> np.ndarray:
    """Indices (sorted, first and last included) of `n` points of a polyline (shape (m, d)):
    Douglas-Peucker to a fixed count, the path simplification of the paper's experiments.

    Start from both ends and repeatedly add the sample farthest from the current
    simplification, where a sample's distance is its perpendicular distance to the *line*
    through the ends of its segment (not to the segment), segments scanned in order, the
    first strict maximum kept. This is the authors' `DouglasPeuckerPoints` /
    `DouglasPeuckerPoints2` (`scripts/downsampling.py` of brenhertel/LfD-Perturbations,
    the code the reference results in `shared/data/reference/` were re-run with): it
    reproduces those files' `downsample_indices` of `jaco_box_pushing.h5` and the
    100-node `box2.h5` demonstration exactly (tests/engine/test_paper.py). Two departures
    where theirs breaks: a segment whose ends coincide measures plain distances to its
    start (theirs divides by zero), and when no sample lies off the simplification the
    reduction stops short of `n` (theirs re-inserts sample 0).

    (`springline.bridge.paths.simplify` is the bridge's simplification by tolerance, with
    distances to the segment, for sampling a path; it is not the paper's.)
    """
    points = np.asarray(points, dtype=float)
    m = len(points)
    inds = [0, m - 1]
    while len(inds) < min(n, m):
        best_d, best_i, best_seg = 0.0, -1, -1
        for seg in range(len(inds) - 1):
            a, b = inds[seg], inds[seg + 1]
            chord = points[b] - points[a]
            norm = float(np.linalg.norm(chord))
            rel = points[a:b] - points[a]
            if norm > 0:
                unit = chord / norm
                d = np.linalg.norm(rel - (rel @ unit)[:, None] * unit, axis=1)
            else:
                d = np.linalg.norm(rel, axis=1)
            k = int(np.argmax(d))
            if d[k] > best_d:
                best_d, best_i, best_seg = float(d[k]), a + k, seg
        if best_i < 0:
            break
        inds.insert(best_seg + 1, best_i)
    return np.array(sorted(inds))


def via_point_problem() -> Problem:
    """The paper's 1-D via-point experiment: x = sin t + 0.01 t^2 - 0.05 (t - 5)^2."""
    t = np.linspace(0.0, 10.0, 50)
    x = np.sin(t) + 0.01 * t**2 - 0.05 * (t - 5) ** 2
    return Problem.model_validate(
        {
            "demonstrations": [{"points": x[:, None].tolist()}],
            "stretch": 8.0,
            "bend": 8.0,
            "normalize": False,
            "constraints": [
                {"id": "start", "node": 0, "center": [x[0]]},
                {"id": "via", "node": 22, "center": [x[22]], "radius": 0.01},
                {"id": "end", "node": -1, "center": [x[-1]]},
            ],
        }
    )


def _h5(name: str):
    try:
        import h5py
    except ImportError as exc:  # an optional extra of springline-engine
        raise ImportError(
            "reading the paper's recordings needs h5py: install springline-engine[data] "
            "(or `pip install h5py`)"
        ) from exc

    return h5py.File(recording(name), "r")


def obstacle_problem(confidence: float = 0.0, *, segment_clearance: bool = True) -> Problem:
    """The paper's 2-D obstacle experiment (box2.h5, normalized demo 1, 100 points)."""
    with _h5("box2.h5") as f:
        g = f["normalized"]["1"]
        xy = np.column_stack([np.asarray(g["x"]).ravel(), np.asarray(g["y"]).ravel()])
    xy = (xy - xy[-1]) * 100.0
    xy[:, 0] = -np.abs(xy[:, 0])
    xy[:, 1] = np.abs(xy[:, 1])
    demo = xy[douglas_peucker(xy, 100)]
    return Problem.model_validate(
        {
            "demonstrations": [{"points": demo.tolist()}],
            "stretch": 150.0,
            "bend": 40.0,
            "normalize": False,
            "constraints": [
                {"id": "start", "node": 0, "center": demo[0].tolist()},
                {"id": "end", "node": -1, "center": demo[-1].tolist()},
            ],
            "obstacles": [{"id": "box", "kind": "box", "min": [-48.5, 12.5], "max": [-31.5, 19.5]}],
            "obstacle_confidence": confidence,
            "segment_clearance": segment_clearance,
        }
    )


def jaco_box_problem(confidence: float = 0.0, nodes: int = 50) -> Problem:
    """The paper's real-world experiment: the Jaco2 box-opening demonstration, x and y of
    every node held in an L1 ball of radius (1 - confidence) 0.05 m around it."""
    with _h5("jaco_box_pushing.h5") as f:
        pos = np.asarray(f["cartesian_info"]["positions"], dtype=float)
    demo = pos[douglas_peucker(pos, nodes)]
    radius = (1.0 - confidence) * 0.05
    return Problem.model_validate(
        {
            "demonstrations": [{"points": demo.tolist()}],
            "stretch": 1.0,
            "bend": 1.0,
            "normalize": False,
            "constraints": [
                {
                    "id": f"xy_{j}",
                    "node": j,
                    "center": demo[j].tolist(),
                    "radius": radius,
                    "dims": [0, 1],
                }
                for j in range(len(demo))
            ],
        }
    )
