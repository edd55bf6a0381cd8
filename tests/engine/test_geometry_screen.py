"""The screened polyline clearance (bounding-box lower bounds, nearer-end upper bounds)
equals the clearance measured on every segment."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from springline.engine import geometry


def brute_clearance(shapes: list[geometry.Shape], x: np.ndarray) -> float:
    return min(float(geometry.segment_distance(s, x[:-1], x[1:]).min()) for s in shapes)


@st.composite
def scenes(draw) -> tuple[list[geometry.Shape], np.ndarray]:
    k = draw(st.integers(1, 3))
    n = draw(st.integers(2, 40))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(scale=draw(st.sampled_from([0.01, 0.1, 0.5])), size=(n, k)), axis=0)
    shapes: list[geometry.Shape] = []
    for _ in range(draw(st.integers(1, 3))):
        c = x[rng.integers(n)] + rng.normal(scale=0.3, size=k)
        if rng.random() < 0.5:
            shapes.append(geometry.Sphere(c, float(rng.uniform(0.01, 0.3))))
        else:
            half = rng.uniform(0.01, 0.3, size=k)
            shapes.append(geometry.Box(c - half, c + half))
    return shapes, x


@settings(max_examples=300, deadline=None)
@given(scenes())
def test_screened_clearance_is_exact(scene: tuple[list[geometry.Shape], np.ndarray]) -> None:
    shapes, x = scene
    assert geometry.polyline_clearance(shapes, x) == brute_clearance(shapes, x)
