"""Perturbation sweeps: the properties every sweep must have, and u_upper against the reference.

On every sweep: `objective >= lower_bound - tol` (and `lower_bound` is the formula),
p*(u) non-increasing and convex (second differences >= -tol), dual(u) non-increasing,
p* constant past u_upper with dual 0 there, confidence 1 at u = -r and 0 from u_upper on.
`u_upper` is checked with the reference: re-solved at u_upper - eps the dual is positive, at
u_upper + eps it is zero, and the zero crossing of the last linear piece is u_upper.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[1] / "service"))  # service_support
import _reference as ref

from springline.engine import InfeasibleError, sensitivity, solve
from springline.engine import reproduce as reproduce_mod
from springline.engine.examples import via_point_problem
from springline.schemas import (
    Demonstration,
    PointConstraint,
    Problem,
    SensitivityRequest,
    SphereObstacle,
)


def paper_1d() -> Problem:
    """The paper's 1-D via-point experiment (springline.engine.examples), segments off."""
    return via_point_problem().model_copy(update={"segment_clearance": False})


def obstacle_2d() -> Problem:
    t = np.linspace(0.0, 1.0, 30)
    pts = np.column_stack([t, 0.4 * np.sin(np.pi * t)])
    return Problem(
        demonstrations=[Demonstration(points=pts.tolist())],
        stretch=2.0,
        bend=1.0,
        constraints=[
            PointConstraint(id="start", node=0, center=pts[0].tolist()),
            PointConstraint(id="goal", node=-1, center=pts[-1].tolist()),
            PointConstraint(id="via", node=8, center=[0.25, 0.34], radius=0.01),
        ],
        obstacles=[SphereObstacle(id="ball", center=[0.5, 0.2], radius=0.15)],
        obstacle_confidence=0.5,
        segment_clearance=False,
    )


def sweep_properties(
    problem: Problem, cid: str, result, *, u_max_auto: bool, u_min: float | None = None
) -> list[str]:
    """Every property a sweep must have; returns the violations."""
    out: list[str] = []
    c = next(c for c in problem.constraints if c.id == cid)
    r, u0 = c.radius, c.perturbation
    s = result.samples
    u = np.array([p.u for p in s])
    p = np.array([p.objective for p in s])
    lam = np.array([p.dual for p in s])
    lb = np.array([p.lower_bound for p in s])
    otol = 1e-8 * max(1.0, abs(result.objective0))
    dtol = 1e-6 * max(1.0, result.dual0, float(lam.max()))
    if result.radius != r:
        out.append(f"radius {result.radius} != {r}")
    if np.any(np.diff(u) <= 0) or not np.allclose(np.diff(u), np.diff(u)[0], rtol=1e-9):
        out.append("u not evenly spaced and increasing")
    first = -r if u_min is None else u_min
    if abs(u[0] - first) > 1e-12 * (1 + r):
        out.append(f"first u {u[0]} != u_min {first}")
    want_lb = result.objective0 - result.dual0 * (u - u0)
    if np.max(np.abs(lb - want_lb)) > otol:
        out.append("lower_bound is not objective0 - dual0 (u - u0)")
    if np.any(p < lb - otol):
        i = int(np.argmin(p - lb))
        out.append(f"objective {p[i]} below lower bound {lb[i]} at u = {u[i]}")
    if np.any(np.diff(p) > otol):
        out.append(f"p*(u) increases: max step {np.max(np.diff(p)):.3g}")
    if len(p) >= 3:
        second = p[2:] - 2 * p[1:-1] + p[:-2]
        if np.any(second < -otol):
            out.append(f"p*(u) not convex: second difference {np.min(second):.3g}")
    if np.any(np.diff(lam) > dtol):
        out.append(f"dual(u) increases: max step {np.max(np.diff(lam)):.3g}")
    if np.any(lam < 0):
        out.append("negative dual")
    uu = result.u_upper
    if uu is None:
        return [*out, "u_upper missing"]
    if u_max_auto and abs(u[-1] - (uu + 0.25 * (uu - u[0]))) > 1e-9 * (1 + abs(uu) + r):
        out.append(f"auto u_max {u[-1]} != u_upper + 0.25 (u_upper - u_min)")
    past = u >= uu + 1e-9 * (1 + abs(uu))
    if past.any():
        flat = p[past]
        if np.max(np.abs(flat - flat[0])) > otol:
            out.append(f"p* not constant past u_upper: spread {np.ptp(flat):.3g}")
        if np.max(lam[past]) > dtol:
            out.append(f"dual {np.max(lam[past]):.3g} past u_upper")
    before = u < uu - 1e-6 * (uu + r)
    if before.any() and np.min(lam[before]) <= 0.0:
        out.append("dual zero before u_upper")
    for smp in s:
        if smp.confidence is None:
            out.append(f"confidence missing at u = {smp.u}")
            continue
        want = ref.confidence(uu, smp.u, r)
        if abs(smp.confidence - want) > 1e-9:
            out.append(f"confidence {smp.confidence} != {want} at u = {smp.u}")
    if s[0].confidence is not None and abs(s[0].u + r) < 1e-12 and abs(s[0].confidence - 1) > 1e-9:
        out.append(f"confidence {s[0].confidence} at u = -r, expected 1")
    if ref.confidence(uu, uu, r) != 0.0:
        out.append("confidence at u_upper is not 0")
    return out


def u_upper_against_reference(problem: Problem, cid: str, uu: float) -> list[str]:
    """Re-solve with the reference around u_upper: dual > 0 just below, ~0 just above.

    The critical set stays the base problem's during a sweep (only this bound moves).
    """
    c = next(c for c in problem.constraints if c.id == cid)
    width = uu + c.radius
    eps = 1e-4 * max(width, 1e-6)
    base = ref.solve(problem)
    crit = set(base.critical)
    floor = 1e-8 * max(1.0, base.by_id()[cid].dual)
    _, below = ref.dual_at(problem, cid, uu - eps, crit)
    _, below2 = ref.dual_at(problem, cid, uu - 2 * eps, crit)
    _, above = ref.dual_at(problem, cid, uu + eps, crit)
    out = []
    if below <= floor:
        out.append(f"reference dual {below:.3g} at u_upper - eps: constraint already inactive")
    if above > floor:
        out.append(f"reference dual {above:.3g} at u_upper + eps: constraint still active")
    if below > floor and below2 > below:
        # The last piece of dual(u) is linear: its zero crossing is the breakpoint.
        crossing = (uu - eps) + below * eps / (below2 - below)
        if abs(crossing - uu) > 1e-6 * max(width, 1e-6):
            out.append(f"u_upper {uu!r} != zero crossing {crossing!r} of the last dual piece")
    return out


def test_paper_1d_sweep_properties() -> None:
    problem = paper_1d()
    result = sensitivity(SensitivityRequest(problem=problem, constraint="via", samples=50))
    assert not sweep_properties(problem, "via", result, u_max_auto=True)
    assert not u_upper_against_reference(problem, "via", result.u_upper)
    rep = solve(problem)
    via = next(c for c in rep.constraints if c.id == "via")
    assert result.objective0 == pytest.approx(rep.objective, rel=1e-9)
    assert result.dual0 == pytest.approx(via.dual, rel=1e-6)
    assert via.u_upper == pytest.approx(result.u_upper, rel=1e-6, abs=1e-9)


def test_paper_1d_sweep_of_a_pinned_end() -> None:
    """r = 0: u from 0, dual0 the smallest multiplier, the lower bound still holds."""
    problem = paper_1d()
    result = sensitivity(SensitivityRequest(problem=problem, constraint="end", samples=30))
    assert not sweep_properties(problem, "end", result, u_max_auto=True)
    res = ref.solve(problem)
    assert result.dual0 == pytest.approx(res.by_id()["end"].dual, rel=1e-6)
    assert not u_upper_against_reference(problem, "end", result.u_upper)


def test_sweep_samples_agree_with_reference() -> None:
    problem = paper_1d()
    result = sensitivity(
        SensitivityRequest(problem=problem, constraint="via", u_min=-0.005, u_max=0.3, samples=13)
    )
    assert not sweep_properties(problem, "via", result, u_max_auto=False, u_min=-0.005)
    assert result.samples[-1].u == pytest.approx(0.3, rel=1e-12)
    for smp in result.samples[::3]:
        obj, lam = ref.dual_at(problem, "via", smp.u)
        assert smp.objective == pytest.approx(obj, rel=1e-8)
        assert abs(smp.dual - lam) <= ref.dual_tol(smp.dual, lam, result.dual0)
        if smp.reproduction is not None:
            x = ref.solve(problem, perturbations={"via": smp.u}).x
            assert np.max(np.abs(np.asarray(smp.reproduction) - x)) <= 1e-6 * (1 + np.abs(x).max())


def test_obstacle_problem_sweep_properties() -> None:
    """The critical set of the base problem stays fixed along the sweep (a set that grew with
    u would make p*(u) non-convex: here it would grow from 2 to 4 nodes)."""
    problem = obstacle_2d()
    res = ref.solve(problem)
    assert res.by_id()["via"].active and res.critical
    result = sensitivity(SensitivityRequest(problem=problem, constraint="via", samples=25))
    assert not sweep_properties(problem, "via", result, u_max_auto=True)
    assert not u_upper_against_reference(problem, "via", result.u_upper)


SWEEP_SETTINGS = settings(
    max_examples=12,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


def random_sweep(problem: Problem) -> None:
    try:
        res = ref.solve(problem)
    except ref.RefInfeasible:
        assume(False)
        return
    assume(res.status.endswith("+polished"))
    scale = max([c.dual for c in res.constraints], default=0.0)
    active = [c for c in res.constraints if c.kind == "point" and c.dual > 1e-4 * max(1, scale)]
    assume(active)
    cid = active[0].id
    result = sensitivity(
        SensitivityRequest(problem=problem, constraint=cid, samples=20, reproductions=False)
    )
    msgs = sweep_properties(problem, cid, result, u_max_auto=True)
    msgs += u_upper_against_reference(problem, cid, result.u_upper)
    assert not msgs, "\n".join(msgs)


@SWEEP_SETTINGS
@given(ref.problems(with_obstacles=False, norms=("l1",)))
def test_random_sweeps_l1(problem: Problem) -> None:
    random_sweep(problem)


@SWEEP_SETTINGS
@given(ref.problems(with_obstacles=False, norms=("linf",)))
def test_random_sweeps_linf(problem: Problem) -> None:
    random_sweep(problem)


def linf_face_problem(norm: str) -> Problem:
    """Node 5 pulled toward (0.5, 0.5), held in a box around (0.8, 0.6): the y face leaves
    the active set at u = 0.09, the x face at u = 0.29 (u_upper)."""
    t = np.linspace(0.0, 1.0, 11)
    pts = np.column_stack([t, t])
    return Problem(
        demonstrations=[Demonstration(points=pts.tolist())],
        constraints=[
            PointConstraint(id="start", node=0, center=[0.0, 0.0]),
            PointConstraint(id="end", node=-1, center=[1.0, 1.0]),
            PointConstraint(id="via", node=5, center=[0.8, 0.6], radius=0.01, norm=norm),
        ],
        segment_clearance=False,
    )


@pytest.mark.parametrize(
    "norm",
    ["l1", "linf"],
)
def test_u_upper_past_an_active_set_change(norm: str) -> None:
    problem = linf_face_problem(norm)
    result = sensitivity(
        SensitivityRequest(problem=problem, constraint="via", samples=30, reproductions=False)
    )
    assert not u_upper_against_reference(problem, "via", result.u_upper)
    assert not sweep_properties(problem, "via", result, u_max_auto=True)
    if norm == "linf":
        assert result.u_upper == pytest.approx(0.29, abs=1e-9)
    rep = solve(problem)
    via = next(c for c in rep.constraints if c.id == "via")
    assert via.u_upper == pytest.approx(result.u_upper, abs=1e-9)


def _walked_u_upper(problem: Problem, monkeypatch: pytest.MonkeyPatch) -> dict[str, float]:
    """u_upper of every active point constraint by the homotopy walk (the fallback path)."""
    with monkeypatch.context() as m:
        m.setattr(reproduce_mod.Reproducer, "_u_upper_relaxed", lambda self, k, state: None)
        rep = solve(problem.model_copy(update={"confidence": True}))
    return {c.id: c.u_upper for c in rep.constraints if c.kind == "point" and c.dual > 0}


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(ref.problems(with_obstacles=True))
def test_relaxed_u_upper_agrees_with_the_walk(problem: Problem) -> None:
    """u_upper from the problem without the constraint (one exact solve) equals u_upper
    found by walking the path of the perturbation until the multiplier reaches zero."""
    monkeypatch = pytest.MonkeyPatch()
    try:
        rep = solve(problem.model_copy(update={"confidence": True}))
        walked = _walked_u_upper(problem, monkeypatch)
    except InfeasibleError:
        assume(False)  # the strategy can draw a point constraint inside an obstacle
    finally:
        monkeypatch.undo()
    scale = 1.0 + max(abs(v) for pt in problem.demonstrations[0].points for v in pt)
    for c in rep.constraints:
        if c.kind != "point" or c.dual <= 0 or c.id not in walked:
            continue
        assert c.u_upper == pytest.approx(walked[c.id], abs=1e-6 * scale), c.id


def _qp_optimum(P, q, A, l, u) -> np.ndarray:
    """min 1/2 v'Pv + q'v s.t. l <= Av <= u by cvxpy + Clarabel (infinite bounds dropped)."""
    import cvxpy as cp

    v = cp.Variable(P.shape[0])
    up, lo = u < 1e29, l > -1e29
    cons = []
    if up.any():
        cons.append(A[up] @ v <= u[up])
    if lo.any():
        cons.append(A[lo] @ v >= l[lo])
    objective = cp.Minimize(0.5 * cp.quad_form(v, cp.psd_wrap(P)) + q @ v)
    cp.Problem(objective, cons).solve(
        solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12
    )
    return np.asarray(v.value)


def _deletions(problem: Problem, monkeypatch: pytest.MonkeyPatch) -> list[tuple]:
    """Every relaxed problem answered by deleting rows from the final factorization:
    (QP, l, u, answer) for each, while solving `problem` with confidence."""
    from springline.engine.qp import QP

    calls: list[tuple] = []
    original = QP.solve_without

    def spy(self, l, u, freed, v, bounds=None):
        res = original(self, l, u, freed, v, bounds)
        calls.append((self, l.copy(), u.copy(), res))
        return res

    with monkeypatch.context() as m:
        m.setattr(QP, "solve_without", spy)
        solve(problem.model_copy(update={"confidence": True}))
    return calls


def test_deleted_rows_give_the_relaxed_optimum() -> None:
    """On the service's sample problem every u_upper comes from the final factorization
    with the constraint's rows deleted (no new factorization), and each such answer is the
    optimum of the relaxed QP as cvxpy + Clarabel finds it."""
    from service_support import sample_problem

    problem = Problem.model_validate(sample_problem(30, confidence=True))
    calls = _deletions(problem, pytest.MonkeyPatch())
    assert len(calls) == 3 and all(res is not None for *_, res in calls)
    for qp, l, u, res in calls:
        ref_v = _qp_optimum(qp.P_full, qp.q, qp.A_csr, l, u)
        nz = qp.layout.n_nodes * qp.layout.dim
        assert np.abs(res.v[:nz] - ref_v[:nz]).max() <= 1e-6, "positions differ"
        assert res.kkt <= 1e-11


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(ref.problems(with_obstacles=True))
def test_deletion_answers_are_relaxed_optima(problem: Problem) -> None:
    """Whatever the problem, an answer the row deletion accepts is the optimum of the
    relaxed QP (checked against cvxpy + Clarabel), and a refused one falls back silently."""
    try:
        calls = _deletions(problem, pytest.MonkeyPatch())
    except InfeasibleError:
        assume(False)  # the strategy can draw a point constraint inside an obstacle
    for qp, l, u, res in calls:
        if res is None:
            continue
        ref_v = _qp_optimum(qp.P_full, qp.q, qp.A_csr, l, u)
        nz = qp.layout.n_nodes * qp.layout.dim
        scale = 1.0 + float(np.abs(ref_v[:nz]).max())
        assert np.abs(res.v[:nz] - ref_v[:nz]).max() <= 1e-6 * scale
