"""The view's solve and family in a forked child (`viewer.solving.start`): the same
reproductions as in process, the engine's refusal raised in the parent, nothing forked when
there is nothing to compute."""

from __future__ import annotations

import pytest

from springline import engine
from springline.viewer import solving

from .problems import box_problem

LEVELS = [0.0, 0.5, 1.0]

pytestmark = pytest.mark.skipif(not solving.forks(), reason="the view forks on Linux only")


def test_the_child_computes_what_this_process_would() -> None:
    pending = solving.start(box_problem(), None, LEVELS)
    assert pending.forked
    here = solving.compute(box_problem(), None, LEVELS)
    there = pending.result()
    assert sorted(there) == sorted(here) == LEVELS
    for level in LEVELS:
        assert there[level].objective == here[level].objective
        assert there[level].reproduction == here[level].reproduction
        assert there[level].critical == here[level].critical
    assert pending.exitcode == 0


def test_a_refusal_in_the_child_is_raised_here() -> None:
    problem = box_problem()
    start = problem.constraints[0]
    # node 0 pinned inside the box: no feasible reproduction
    inside = start.model_copy(update={"center": [1.1, 0.25]})
    bad = problem.model_copy(update={"constraints": [inside, *problem.constraints[1:]]})
    with pytest.raises(engine.EngineError):
        engine.solve(bad)
    pending = solving.start(bad, None, LEVELS)
    assert pending.forked
    with pytest.raises(engine.EngineError):
        pending.result()


def test_nothing_to_compute_forks_nothing() -> None:
    problem = box_problem()
    rep = engine.solve(problem)
    pending = solving.start(problem, rep, [problem.obstacle_confidence])
    assert not pending.forked and pending.result() == {problem.obstacle_confidence: rep}
