"""The optional progress callback of `sensitivity` and `family`: counts that only grow,
start at (0, n) once set up and end at (n, n), and results equal to a call without it."""

from __future__ import annotations

import numpy as np
import pytest

from springline.engine import family, sensitivity
from springline.engine.examples import obstacle_problem, via_point_problem
from springline.schemas import FamilyRequest, Problem, SensitivityRequest


def _checked(calls: list[tuple[int, int]], total: int) -> None:
    assert calls[0] == (0, total) and calls[-1] == (total, total)
    assert all(t == total for _, t in calls)
    done = [d for d, _ in calls]
    assert done == sorted(done) and all(0 <= d <= total for d in done)


@pytest.mark.parametrize(
    ("problem", "constraint"),
    [(via_point_problem(), "via"), (obstacle_problem(), "end")],
    ids=["via-1d", "obstacle-2d"],
)
def test_a_sweep_reports_its_samples_as_they_are_read(problem: Problem, constraint: str) -> None:
    request = SensitivityRequest(problem=problem, constraint=constraint, samples=37)
    calls: list[tuple[int, int]] = []
    with_progress = sensitivity(request, progress=lambda d, t: calls.append((d, t)))
    _checked(calls, 37)
    assert len(calls) > 2  # more than the start and the end: the path is read piece by piece
    plain = sensitivity(request)
    for a, b in zip(with_progress.samples, plain.samples, strict=True):
        assert a.u == b.u and a.objective == b.objective and a.dual == b.dual
        np.testing.assert_array_equal(a.reproduction, b.reproduction)


def test_a_family_reports_each_level() -> None:
    request = FamilyRequest(problem=obstacle_problem(), levels=[0.0, 0.25, 0.5, 1.0])
    calls: list[tuple[int, int]] = []
    result = family(request, progress=lambda d, t: calls.append((d, t)))
    assert calls == [(0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]
    plain = family(request)
    assert [r.objective for r in result.reproductions] == [r.objective for r in plain.reproductions]
