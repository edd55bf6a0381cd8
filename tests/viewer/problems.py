"""Small problems the viewer tests draw (no recordings needed)."""

from __future__ import annotations

import numpy as np

from springline.schemas import Problem


def box_problem() -> Problem:
    """2-D: an arc over a box, pulled down by a via point so that four nodes near the box
    are critical (sigma_s = 0.5): every kind of thing the view draws."""
    x = np.linspace(0, 2, 30)
    y = 0.6 * np.sin(np.pi * x / 2)
    return Problem.model_validate(
        {
            "demonstrations": [{"points": np.c_[x, y].tolist()}],
            "nodes": 40,
            "stretch": 2.0,
            "bend": 4.0,
            "constraints": [
                {"id": "start", "node": 0, "center": [0.0, 0.0]},
                {"id": "via", "node": 7, "center": [0.45, -0.05], "radius": 0.03},
                {"id": "goal", "node": -1, "center": [2.0, 0.0], "radius": 0.01},
            ],
            "obstacles": [{"id": "box", "kind": "box", "min": [0.9, 0.0], "max": [1.3, 0.5]}],
            "obstacle_confidence": 0.5,
        }
    )


def helix_problem() -> Problem:
    """3-D: a helix with an L1 ball via point and an L-inf goal box."""
    t = np.linspace(0, 1, 25)
    pts = np.c_[np.cos(3 * t), np.sin(3 * t), t]
    return Problem.model_validate(
        {
            "demonstrations": [{"points": pts.tolist()}],
            "nodes": 25,
            "constraints": [
                {"id": "start", "node": 0, "center": pts[0].tolist()},
                {"id": "via", "node": 12, "center": [0.0, 1.1, 0.5], "radius": 0.05},
                {"id": "goal", "node": -1, "center": pts[-1].tolist(), "radius": 0.02,
                 "norm": "linf"},
            ],
        }
    )  # fmt: skip
