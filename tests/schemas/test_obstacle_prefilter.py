"""The bounding-box screen inside `first_entry` never hides a sample or segment that enters
an obstacle: it finds the same first entry as testing every sample and segment in turn."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from springline.schemas import BoxObstacle, SphereObstacle
from springline.schemas.problem import first_entry, obstacle_contains, segment_enters

coord = st.floats(-2.0, 2.0, allow_nan=False)
point = st.lists(coord, min_size=3, max_size=3)


@st.composite
def obstacles(draw):
    if draw(st.booleans()):
        lo = draw(point)
        size = draw(st.lists(st.floats(0.01, 1.5), min_size=3, max_size=3))
        return BoxObstacle(id="b", min=lo, max=[a + s for a, s in zip(lo, size, strict=True)])
    return SphereObstacle(id="s", center=draw(point), radius=draw(st.floats(0.01, 1.5)))


def unscreened(o, pts, dims):
    """Every sample, then the segment after it, tested in order with no screen."""
    for j, p in enumerate(pts):
        if obstacle_contains(o, p, dims):
            return j, True
        if j + 1 < len(pts) and segment_enters(o, p, pts[j + 1], dims):
            return j + 1, False
    return None


@settings(max_examples=600, derandomize=True, database=None)
@given(
    obstacles(),
    st.lists(point, min_size=1, max_size=12),
    st.sampled_from([[0, 1, 2], [0, 1], [2]]),
)
def test_the_screen_finds_the_same_first_entry_as_testing_everything(o, pts, dims) -> None:
    assert first_entry(o, pts, dims) == unscreened(o, pts, dims)


def test_entries_are_found_at_a_sample_and_between_samples() -> None:
    box = BoxObstacle(id="b", min=[0.4, -0.1, -1], max=[0.6, 0.1, 1])
    dims = [0, 1]
    # the way into an inside sample crosses the boundary first: the segment is named
    assert first_entry(box, [[0, 0, 0], [0.5, 0, 0], [1, 0, 0]], dims) == (1, False)
    assert first_entry(box, [[0, 0, 0], [1, 0, 0]], dims) == (1, False)
    assert first_entry(box, [[0.5, 0, 0], [1, 0, 0]], dims) == (0, True)
    assert first_entry(box, [[0, 0.5, 0], [1, 0.5, 0]], dims) is None
    assert first_entry(box, [[0.5, 0, 5]], dims) == (0, True)  # dims 2 is not constrained
