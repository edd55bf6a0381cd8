"""The README's example problem (README.md, "Using the engine from Python"), as a dict."""

from __future__ import annotations

import copy
from typing import Any

README_EXAMPLE: dict[str, Any] = {
    "demonstrations": [{"points": [[0.0, 0.0], [0.5, 0.4], [1.0, 0.5], [1.5, 0.4], [2.0, 0.0]]}],
    "nodes": 40,
    "stretch": 0.1,
    "bend": 0.1,
    "constraints": [
        {"id": "start", "node": 0, "center": [0.0, 0.0]},
        {"id": "via", "node": 20, "center": [1.0, 0.3], "radius": 0.02},
        {"id": "goal", "node": -1, "center": [2.0, 0.0]},
    ],
    "obstacles": [{"id": "ball", "kind": "sphere", "center": [1.5, 0.1], "radius": 0.15}],
    "obstacle_confidence": 0.5,
}
"""Two dimensions, 40 nodes, start, via point and goal, one sphere at confidence 0.5; do not
change it in place: `readme_example()` is a copy to edit."""


def readme_example() -> dict[str, Any]:
    """A fresh deep copy of `README_EXAMPLE`, to change."""
    return copy.deepcopy(README_EXAMPLE)
