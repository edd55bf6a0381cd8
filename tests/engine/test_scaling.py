"""Magnitude-safe numerics: a problem in other units (lengths times k, the objective's weights
times s) gives the same answer by the scale law, certified as tightly; a problem the solver
cannot certify is refused as ill-conditioned, located, never a solver failure."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from springline import engine
from springline.engine.api import compile_problem, reproduction
from springline.engine.conditioning import free_ball_conflict
from springline.engine.qp import QP
from springline.engine.scaling import Scaling
from springline.schemas import FamilyRequest, Problem, Reproduction, SensitivityRequest

KKT = 1e-12


def base(normalize: bool = True, weight: float = 1.0) -> dict[str, Any]:
    """The README's example: a via point, a sphere, obstacle confidence 0.5 (extent 2)."""
    return {
        "demonstrations": [
            {
                "points": [[0.0, 0.0], [0.5, 0.4], [1.0, 0.5], [1.5, 0.4], [2.0, 0.0]],
                "weight": weight,
            },
            {
                "points": [[0.0, 0.1], [0.6, 0.5], [1.0, 0.6], [1.4, 0.5], [2.0, 0.1]],
                "weight": 2.0 * weight,
            },
        ],
        "nodes": 40,
        "stretch": 0.1,
        "bend": 0.1,
        "normalize": normalize,
        "constraints": [
            {"id": "start", "node": 0, "center": [0.0, 0.0]},
            {"id": "via", "node": 20, "center": [1.0, 0.3], "radius": 0.02},
            {"id": "goal", "node": -1, "center": [2.0, 0.0], "norm": "linf", "radius": 0.01},
        ],
        "obstacles": [{"id": "ball", "kind": "sphere", "center": [1.5, 0.1], "radius": 0.15}],
        "obstacle_confidence": 0.5,
    }


def scaled(p: dict[str, Any], k: float, s: float = 1.0) -> dict[str, Any]:
    """`p` with every length times k and every weight of the objective times s (the data
    weights only when normalize is false: normalized, gamma * w does not change)."""
    q = {**p, "stretch": p["stretch"] * s, "bend": p["bend"] * s}
    q["demonstrations"] = [
        {
            "points": [[k * x for x in row] for row in d["points"]],
            "weight": d["weight"] * (1.0 if p["normalize"] else s),
        }
        for d in p["demonstrations"]
    ]
    q["constraints"] = [
        {**c, "center": [k * x for x in c["center"]], "radius": k * c.get("radius", 0.0)}
        for c in p["constraints"]
    ]
    q["obstacles"] = [
        {**o, "center": [k * x for x in o["center"]], "radius": k * o["radius"]}
        for o in p["obstacles"]
    ]
    return q


def assert_scale_law(a: Reproduction, b: Reproduction, k: float, s: float) -> None:
    """b is a in units scaled by k (lengths) and s (weights), to rounding."""
    assert a.solver.kkt_residual <= KKT and b.solver.kkt_residual <= KKT
    x_a, x_b = np.asarray(a.reproduction), np.asarray(b.reproduction)
    assert np.abs(x_b - k * x_a).max() <= 1e-9 * k * np.abs(x_a).max()
    assert b.objective == pytest.approx(k * k * s * a.objective, rel=1e-8)
    for name in ("approximation", "stretching", "bending"):
        ea, eb = getattr(a.energies, name), getattr(b.energies, name)
        assert eb == pytest.approx(k * k * s * ea, rel=1e-7, abs=1e-12 * k * k * s * a.objective)
    assert [c.id for c in b.constraints] == [c.id for c in a.constraints]
    top = max(c.dual for c in a.constraints)
    for ca, cb in zip(a.constraints, b.constraints, strict=True):
        assert cb.active == ca.active, ca.id
        assert cb.dual == pytest.approx(k * s * ca.dual, rel=1e-7, abs=1e-9 * k * s * top), ca.id
        assert cb.value == pytest.approx(k * ca.value, rel=1e-7, abs=1e-9 * k), ca.id
        if ca.u_upper is not None:
            assert cb.u_upper == pytest.approx(k * ca.u_upper, rel=1e-7, abs=1e-9 * k), ca.id
            assert cb.confidence == pytest.approx(ca.confidence, rel=1e-7, abs=1e-9), ca.id
    assert b.critical == a.critical and b.pruned == a.pruned
    assert b.clearance == pytest.approx(k * a.clearance, rel=1e-7, abs=1e-9 * k)
    assert b.confidence == pytest.approx(a.confidence, abs=1e-9)


@pytest.mark.parametrize(
    ("k", "s", "normalize"),
    [
        (1e-5, 1.0, True),
        (3e5, 1.0, True),
        (1.0, 1e5, False),
        (1.0, 1e-5, False),
        (1e-4, 1e4, False),
        (1e5, 1e-4, False),
        (7e-3, 3e5, False),
    ],
)
def test_a_problem_in_other_units_follows_the_scale_law(
    k: float, s: float, normalize: bool
) -> None:
    unit = Problem.model_validate(base(normalize))
    other = Problem.model_validate(scaled(base(normalize), k, s))
    assert not Scaling.of(other).identity  # solved in unit size, mapped back
    assert_scale_law(engine.solve(unit), engine.solve(other), k, s)


@pytest.mark.parametrize("k", [1e-200, 1e-100, 1e-20])
def test_tiny_problems_are_solved_as_exactly_as_unit_ones(k: float) -> None:
    """Within the wire's range, coordinates may be as small as any float: the absolute floors
    of the certificate and the tolerances would otherwise swallow the whole problem."""
    unit = Problem.model_validate(base())
    assert_scale_law(
        engine.solve(unit), engine.solve(Problem.model_validate(scaled(base(), k))), k, 1
    )


def test_sensitivity_and_family_follow_the_scale_law() -> None:
    k, s = 2.5e4, 1e-3
    p, q = base(normalize=False), scaled(base(normalize=False), k, s)
    sa = engine.sensitivity(
        SensitivityRequest.model_validate({"problem": p, "constraint": "via", "samples": 6})
    )
    sb = engine.sensitivity(
        SensitivityRequest.model_validate({"problem": q, "constraint": "via", "samples": 6})
    )
    assert sb.dual0 == pytest.approx(k * s * sa.dual0, rel=1e-7)
    assert sb.objective0 == pytest.approx(k * k * s * sa.objective0, rel=1e-8)
    assert sb.u_upper == pytest.approx(k * sa.u_upper, rel=1e-7)
    for a, b in zip(sa.samples, sb.samples, strict=True):
        assert b.u == pytest.approx(k * a.u, rel=1e-9, abs=1e-12 * k)
        assert b.objective == pytest.approx(k * k * s * a.objective, rel=1e-7)
        assert b.dual == pytest.approx(k * s * a.dual, rel=1e-6, abs=1e-9 * k * s * sa.dual0)
        assert b.lower_bound == pytest.approx(k * k * s * a.lower_bound, rel=1e-7)
        assert b.objective >= b.lower_bound - 1e-9 * abs(b.objective)
        assert np.allclose(b.reproduction, k * np.asarray(a.reproduction), rtol=0, atol=1e-8 * k)
    fa = engine.family(FamilyRequest.model_validate({"problem": p, "levels": [0.0, 1.0]}))
    fb = engine.family(FamilyRequest.model_validate({"problem": q, "levels": [0.0, 1.0]}))
    for a, b in zip(fa.reproductions, fb.reproductions, strict=True):
        assert_scale_law(a, b, k, s)


def test_ordinary_problems_are_solved_as_given() -> None:
    """Within 2^10 of unit size nothing is rescaled: the answer is bit for bit the unscaled
    engine's (the objective cache and every earlier result stay as they were)."""
    problem = Problem.model_validate(base())
    assert Scaling.of(problem).identity
    rep = compile_problem(problem)
    direct = reproduction(rep, rep.reproduce(), with_confidence=True)
    assert engine.solve(problem).reproduction == direct.reproduction


def test_far_constraints_keep_every_bound_finite() -> None:
    """A via point 1e11 demonstration extents away (demonstrations 1e-5 wide, the via at
    1e6) is solved: the scale follows the whole problem, so no bound nears the QP's
    infinity (1e30) and the certificate stays relative."""
    p = scaled(base(), 1e-5)
    p["obstacles"] = []
    p["stretch"] = p["bend"] = 0.0
    p["constraints"][1]["center"] = [1e6, 0.0]
    rep = engine.solve(Problem.model_validate(p))
    assert rep.solver.kkt_residual <= 1e-10  # relative to the largest bound: 1e-11 of 1e6
    assert rep.reproduction[20][0] == pytest.approx(1e6, rel=1e-11)


class _Fails:
    """A QP.solve that never certifies (what an ill-conditioned problem does)."""

    def __call__(self, *args: object, **kwargs: object) -> None:
        raise engine.SolverFailedError("no solver met the KKT check (piqp: 1.0e-03)")


@pytest.mark.parametrize(
    ("update", "loc"),
    [
        ({"stretch": 1e6, "normalize": False}, ["stretch"]),
        ({"bend": 1e6}, ["bend"]),
        (
            {
                "constraints": [
                    *base()["constraints"],
                    {"id": "far", "node": 9, "center": [9e5, 0]},
                ],
                "obstacles": [],  # with the ball, its free ball would prove it infeasible
            },
            ["constraints", 3, "center"],
        ),
    ],
)
def test_an_answer_that_cannot_be_certified_is_refused_as_ill_conditioned(
    update: dict[str, Any], loc: list, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = {**base(), **update}
    monkeypatch.setattr(QP, "solve", _Fails())
    with pytest.raises(engine.IllConditionedError) as info:
        engine.solve(Problem.model_validate(p))
    assert "ill-conditioned" in str(info.value) and "KKT" in str(info.value)
    (where, msg), *_ = info.value.errors
    assert list(where) == loc, msg
    with pytest.raises(engine.IllConditionedError):
        engine.sensitivity(SensitivityRequest.model_validate({"problem": p, "constraint": "via"}))
    with pytest.raises(engine.IllConditionedError):
        engine.family(FamilyRequest.model_validate({"problem": p}))


def test_overflow_inside_the_engine_is_ill_conditioned(monkeypatch: pytest.MonkeyPatch) -> None:
    def overflow(*args: object, **kwargs: object) -> None:
        raise OverflowError("(34, 'Numerical result out of range')")

    monkeypatch.setattr(QP, "solve", overflow)
    with pytest.raises(engine.IllConditionedError):
        engine.solve(Problem.model_validate(base()))


def test_a_constraint_outside_its_free_ball_is_infeasible_not_ill_conditioned() -> None:
    """One demonstration sample 1e6 out (an outlier) puts node 20's anchor there, so its
    free ball (L1 radius: the anchor's distance to the obstacle) cannot reach the via
    point by 0.5 in 1e6: the solvers cannot tell (no certified answer, no certificate),
    the free-ball argument can, and the refusal says infeasible with the ids involved."""
    p = base()
    p["demonstrations"] = [
        {"points": [[0.0, 0.0], [0.5, 0.4], [999999.9999999999, 0.5], [1.5, 0.4], [2.0, 0.0]]}
    ]
    problem = Problem.model_validate(p)
    for call in (
        lambda: engine.solve(problem),
        lambda: engine.family(FamilyRequest(problem=problem, levels=[0.0, 1.0])),
    ):
        with pytest.raises(engine.InfeasibleError) as info:
            call()
        assert info.value.constraints == ["via", "obstacle:ball:20"], info.value.detail
    assert free_ball_conflict(Problem.model_validate(base())) is None


def test_subnormal_extents_are_solved() -> None:
    """Demonstrations 3e-320 wide (subnormal numbers): L is a subnormal power of two, and
    lengths are divided by it (1/L would overflow to infinity)."""
    pts = [[0.0, 0.0], [1e-320, 1e-321], [2e-320, 0.0], [3e-320, 1e-320]]
    problem = Problem.model_validate(
        {
            "demonstrations": [{"points": pts}],
            "nodes": 10,
            "constraints": [{"node": 0, "center": pts[0]}, {"node": -1, "center": pts[-1]}],
        }
    )
    assert Scaling.of(problem).length < 1e-300
    rep = engine.solve(problem)
    assert rep.solver.kkt_residual <= KKT
    x = np.asarray(rep.reproduction)
    assert np.isfinite(x).all() and np.abs(x).max() <= 4e-320
    assert rep.reproduction[0] == [0.0, 0.0] and rep.reproduction[-1] == pts[-1]
