"""The per-process cache of demonstration-derived objectives: reused only for the same
demonstrations and elastic parameters, never changing an answer, and bounded."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from springline.engine import objective, solve
from springline.engine.api import compile_problem
from springline.schemas import Problem

sys.path.insert(0, str(Path(__file__).parents[1] / "service"))
from service_support import sample_problem


def _problem(**changes) -> Problem:
    return Problem.model_validate(sample_problem(40, confidence=True)).model_copy(update=changes)


def test_same_demonstrations_share_one_objective_and_answers_do_not_change() -> None:
    objective.clear_cache()
    base = _problem()
    moved = base.model_copy(deep=True)
    moved.constraints[-1].center[1] += 0.03  # a new goal: the same skill, new constraints
    first = compile_problem(base).c.objective
    assert compile_problem(moved).c.objective is first
    warm = solve(moved)
    objective.clear_cache()
    cold = solve(moved)
    assert compile_problem(moved).c.objective is not first
    np.testing.assert_array_equal(np.asarray(warm.reproduction), np.asarray(cold.reproduction))
    assert [c.dual for c in warm.constraints] == [c.dual for c in cold.constraints]
    assert [c.u_upper for c in warm.constraints] == [c.u_upper for c in cold.constraints]


def test_what_the_objective_depends_on_is_in_the_key() -> None:
    objective.clear_cache()
    base = _problem()
    seen = {id(compile_problem(base).c.objective)}
    demo = base.demonstrations[0]
    nudged = demo.model_copy(update={"points": [[p[0], p[1] + 1e-9, p[2]] for p in demo.points]})
    variants = [
        base.model_copy(update={"stretch": base.stretch * 2}),
        base.model_copy(update={"bend": base.bend + 0.1}),
        base.model_copy(update={"nodes": 41}),
        base.model_copy(update={"demonstrations": [nudged]}),
        base.model_copy(update={"demonstrations": [demo.model_copy(update={"weight": 2.0}), demo]}),
    ]
    for v in variants:
        obj = compile_problem(Problem.model_validate(v.model_dump())).c.objective
        assert id(obj) not in seen
        seen.add(id(obj))


def test_cache_is_bounded_and_skips_large_objectives() -> None:
    objective.clear_cache()
    base = _problem()
    for k in range(objective.CACHE_ENTRIES + 5):
        compile_problem(base.model_copy(update={"stretch": 0.5 + k}))
    assert len(objective._cache) == objective.CACHE_ENTRIES
    objective.clear_cache()
    big = Problem.model_validate(sample_problem(objective.CACHE_MAX_VARIABLES // 3 + 1))
    a = compile_problem(big).c.objective
    assert compile_problem(big).c.objective is not a
    assert not objective._cache
