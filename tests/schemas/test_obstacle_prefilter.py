"""The cheap bounding-box test that screens demonstration segments never hides a segment
or sample that enters an obstacle (it may only skip ones that cannot)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from springline.schemas import BoxObstacle, SphereObstacle
from springline.schemas.problem import (
    _apart,
    obstacle_bounds,
    obstacle_contains,
    segment_enters,
)

coord = st.floats(-2.0, 2.0, allow_nan=False)
point = st.lists(coord, min_size=3, max_size=3)


@st.composite
def obstacles(draw):
    if draw(st.booleans()):
        lo = draw(point)
        size = draw(st.lists(st.floats(0.01, 1.5), min_size=3, max_size=3))
        return BoxObstacle(id="b", min=lo, max=[a + s for a, s in zip(lo, size, strict=True)])
    return SphereObstacle(id="s", center=draw(point), radius=draw(st.floats(0.01, 1.5)))


@settings(max_examples=400, derandomize=True, database=None)
@given(obstacles(), point, point, st.sampled_from([[0, 1, 2], [0, 1], [2]]))
def test_apart_implies_clear(o, p, q, dims) -> None:
    lo, hi = obstacle_bounds(o, dims)
    if _apart(p, q, lo, hi, dims):
        assert not segment_enters(o, p, q, dims)
        assert not obstacle_contains(o, p, dims)
        assert not obstacle_contains(o, q, dims)
