"""The engine agrees with the independent cvxpy + Clarabel reference on random problems.

Hypothesis draws small problems (1-3 dims, 1-2 weighted demonstrations, time association,
normalize on/off, l1/linf point constraints on dims subsets with radius 0 or > 0 and
perturbations, box and sphere obstacles the demonstrations avoid, prune on/off,
segment_clearance off). For each: objective (1e-8 rel), energies, reproduction, every
unique dual (1e-6 rel + floor), the smallest multiplier of pinned constraints, the
critical set; the KKT conditions of the engine's own answer from first principles; and
exact pruning equal to the unpruned problem. Seeded (`derandomize`) so CI is reproducible.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

sys.path.insert(0, str(Path(__file__).parent))
import _reference as ref

from springline.engine import InfeasibleError, solve
from springline.schemas import (
    Demonstration,
    PointConstraint,
    Problem,
    SphereObstacle,
)


def seeded(max_examples: int) -> settings:
    """A fixed, reproducible profile (CI runs the same examples every time)."""
    return settings(
        max_examples=max_examples,
        derandomize=True,
        database=None,
        deadline=None,
        print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    )


KKT_TOL = 1e-7


def reference_answer(problem: Problem) -> tuple[ref.RefResult | None, str]:
    """(reference answer or None when infeasible, why the draw is degenerate or "")."""
    try:
        res = ref.solve(problem)
    except ref.RefInfeasible:
        return None, ""
    # The polished active-set solve succeeds exactly when the multipliers are unique
    # (no two pinned rows on one coordinate, no dependent active faces on one node).
    if not res.status.endswith("+polished"):
        return res, "multipliers not unique (active-set polish refused)"
    obs = [c.dual for c in res.constraints if c.kind == "obstacle"]
    if obs:
        # A dual within reach of the critical threshold makes the critical set ambiguous.
        thr = ref.critical_threshold(obs)
        if any(thr * 1e-2 < lam < thr * 1e2 for lam in obs):
            return res, "an obstacle dual is near the critical threshold"
    return res, ""


def with_(problem: Problem, **update) -> Problem:
    return Problem(**{**problem.model_dump(), **update})


def check_confidence_fields(problem: Problem, rep) -> list[str]:
    """Internal consistency of u_upper / confidence with docs/engine.md's formula."""
    out = []
    shaping = []
    for c in rep.constraints:
        if c.kind == "point" and problem.confidence:
            if c.u_upper is None or c.confidence is None:
                out.append(f"{c.id}: confidence asked for, u_upper/confidence missing")
                continue
            if not c.active:
                if c.confidence != 0.0 or abs(c.u_upper - c.perturbation) > 1e-9:
                    out.append(f"{c.id}: inactive but u_upper {c.u_upper}, conf {c.confidence}")
            else:
                want = ref.confidence(c.u_upper, c.perturbation, c.radius)
                if abs(c.confidence - want) > 1e-9:
                    out.append(f"{c.id}: confidence {c.confidence} != formula {want}")
                shaping.append(c.confidence)
        if c.kind == "obstacle" and c.critical:
            if c.confidence is None or abs(c.confidence - problem.obstacle_confidence) > 1e-12:
                out.append(f"{c.id}: critical, confidence {c.confidence}")
            shaping.append(problem.obstacle_confidence)
    if problem.confidence:
        if shaping and (rep.confidence is None or abs(rep.confidence - min(shaping)) > 1e-9):
            out.append(f"overall confidence {rep.confidence} != least shaping {min(shaping)}")
        if not shaping and rep.confidence is not None:
            out.append(f"overall confidence {rep.confidence} with nothing shaping")
    return out


def agree(problem: Problem, *, hypothesis: bool = True) -> None:
    res, degenerate = reference_answer(problem)
    if hypothesis:
        assume(not degenerate)
    else:
        assert not degenerate, degenerate
    if res is None:
        with pytest.raises(InfeasibleError):
            solve(problem)
        return
    rep = solve(problem)
    msgs = ref.compare(problem, rep, res)
    k = ref.engine_kkt(problem, rep, res)
    xscale = 1.0 + float(np.max(np.abs(res.x)))
    if k.stationarity > KKT_TOL:
        msgs.append(f"engine KKT stationarity {k.stationarity:.3g}")
    if k.primal > KKT_TOL * xscale:
        msgs.append(f"engine KKT primal violation {k.primal:.3g}")
    if k.complementarity > KKT_TOL:
        msgs.append(f"engine KKT complementarity {k.complementarity:.3g}")
    if k.dual_sign > 0.0:
        msgs.append(f"engine negative dual {-k.dual_sign:.3g}")
    assert not msgs, f"engine solver {rep.solver}\n" + "\n".join(msgs)
    assert not check_confidence_fields(problem, rep), check_confidence_fields(problem, rep)
    if problem.obstacles:
        other = solve(with_(problem, prune=not problem.prune))
        pruned, full = (rep, other) if problem.prune else (other, rep)
        assert not full.pruned, "prune = false still pruned constraints"
        assert pruned.solver.rounds >= 1
        msgs = ref.compare(problem, pruned, ref_from(full, res))
        assert not msgs, "pruned vs unpruned:\n" + "\n".join(msgs)


def ref_from(rep, res: ref.RefResult) -> ref.RefResult:
    """A reference-shaped copy of an engine answer (to compare two engine answers)."""
    import copy

    by_id = {c.id: c for c in rep.constraints}
    cons = []
    for c in res.constraints:
        cc = copy.copy(c)
        ec = by_id[c.id]
        cc.dual, cc.dual_unique, cc.value, cc.active = ec.dual, ec.dual_unique, ec.value, ec.active
        cc.critical = ec.critical
        cons.append(cc)
    en = rep.energies
    return ref.RefResult(
        x=np.asarray(rep.reproduction, dtype=float),
        objective=rep.objective,
        energies={
            "approximation": en.approximation,
            "stretching": en.stretching,
            "bending": en.bending,
        },
        constraints=cons,
        critical=list(rep.critical),
        status="engine",
    )


@seeded(40)
@given(ref.problems(with_obstacles=False))
def test_agreement_point_constraints(problem: Problem) -> None:
    agree(problem)


@seeded(30)
@given(ref.problems(with_obstacles=True))
def test_agreement_obstacles(problem: Problem) -> None:
    agree(problem)


def test_agreement_fixed_obstacle_problem() -> None:
    """A hand-made 2-D problem where a sphere presses on several nodes (always exercised)."""
    t = np.linspace(0.0, 1.0, 25)
    pts = np.column_stack([t, 0.4 * np.sin(np.pi * t)])
    problem = Problem(
        demonstrations=[Demonstration(points=pts.tolist())],
        stretch=2.0,
        bend=1.0,
        constraints=[
            PointConstraint(id="start", node=0, center=pts[0].tolist()),
            PointConstraint(id="goal", node=-1, center=pts[-1].tolist()),
            PointConstraint(id="via", node=5, center=[0.2, 0.3], radius=0.02, norm="linf"),
        ],
        obstacles=[SphereObstacle(id="ball", center=[0.5, 0.2], radius=0.15)],
        obstacle_confidence=0.5,
        segment_clearance=False,
    )
    res = ref.solve(problem)
    assert res.critical, "the fixture should press on the obstacle"
    agree(problem, hypothesis=False)
    agree(with_(problem, prune=False), hypothesis=False)
