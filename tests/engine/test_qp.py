"""The exact-QP interface (springline.engine.qp): solve, solve_without, the KKT
certificate, the PIQP start and the Clarabel fallback, on QPs of real problems and on
small random ones, each answer against cvxpy + Clarabel."""

from __future__ import annotations

import sys
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).parent))
from test_linear_algebra import pressed_problem

from springline.engine import InfeasibleError, solve
from springline.engine.api import compile_problem
from springline.engine.qp import INF, KKT_TOL, QP, Started, StartFailed, kkt_residual
from springline.schemas import Demonstration, PointConstraint, Problem


def reference(P, q, A, l, u) -> tuple[np.ndarray, float]:
    """The optimum and objective from cvxpy + Clarabel at tight tolerances."""
    n = P.shape[0]
    v = cp.Variable(n)
    up, lo = u < INF / 2, l > -INF / 2
    cons = []
    if up.any():
        cons.append(A[up] @ v <= u[up])
    if lo.any():
        cons.append(A[lo] @ v >= l[lo])
    obj = 0.5 * cp.quad_form(v, cp.psd_wrap(P.toarray())) + q @ v
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    return np.asarray(v.value), float(prob.value)


def random_qp(seed: int, n: int = 12, m: int = 18):
    """A strictly convex QP with two-sided, one-sided, equality and free rows."""
    rng = np.random.default_rng(seed)
    B = rng.normal(size=(n, n))
    P = sp.csr_matrix(B @ B.T + np.eye(n))
    q = rng.normal(size=n)
    A = sp.csr_matrix(rng.normal(size=(m, n)) * (rng.random((m, n)) < 0.5))
    l = -rng.random(m) - 0.1
    u = rng.random(m) + 0.1
    u[:3] = l[:3] = 0.05 * rng.normal(size=3)  # equalities
    l[3:7] = -INF
    u[7:10] = INF
    l[10], u[10] = -INF, INF  # a free row
    return P, q, A, l, u


def objective(P, q, v) -> float:
    return float(0.5 * v @ (P @ v) + q @ v)


@pytest.mark.parametrize("seed", range(6))
def test_solve_is_exact_on_random_qps(seed: int) -> None:
    P, q, A, l, u = random_qp(seed)
    res = QP(P, q, A).solve(l, u)
    assert res.status == "optimal" and res.solver == "piqp"
    assert res.kkt <= 1e-12
    assert kkt_residual(P, q, A, l, u, res.v, res.y) == res.kkt
    v_ref, f_ref = reference(P, q, A, l, u)
    assert abs(objective(P, q, res.v) - f_ref) <= 1e-8 * (1 + abs(f_ref))
    assert np.abs(res.v - v_ref).max() <= 1e-6 * (1 + np.abs(v_ref).max())
    # a second solve of the same QP under new bounds starts from the first answer
    again = QP(P, q, A)
    again.solve(l, u)
    moved = again.solve(l - 0.01, u + 0.01)
    assert moved.kkt <= 1e-12 and moved.solver in ("active-set", "piqp")


def test_certificate_sees_every_kind_of_violation() -> None:
    P, q, A, l, u = random_qp(1)
    res = QP(P, q, A).solve(l, u)
    ok = kkt_residual(P, q, A, l, u, res.v, res.y)
    assert ok <= 1e-12
    shifted = res.v + 1e-3
    assert kkt_residual(P, q, A, l, u, shifted, res.y) > 1e-6  # stationarity or feasibility
    y = res.y.copy()
    y[7] = -1.0  # a lower-bound multiplier on a row without a lower bound
    assert kkt_residual(P, q, A, l, u, res.v, y) > 1e-3
    y = res.y.copy()
    slack = int(np.argmax(np.where(np.abs(res.y) == 0, u - A @ res.v, -np.inf)))
    y[slack] = 0.5  # a multiplier on a slack row: complementarity
    assert kkt_residual(P, q, A, l, u, res.v, y) > 1e-6


class FailingStart:
    """A start that always fails, as PIQP does on numerical trouble."""

    calls = 0

    def __init__(self, P, q, A) -> None:
        pass

    def solve(self, l, u) -> Started:
        FailingStart.calls += 1
        raise StartFailed("injected")


class WrongStart:
    """A start that answers, far from the optimum: the polish corrects it or Clarabel
    takes over; either way the answer is exact."""

    def __init__(self, P, q, A) -> None:
        self.n, self.m = P.shape[0], A.shape[0]

    def solve(self, l, u) -> Started:
        return Started("optimal", np.full(self.n, 1e3), np.full(self.m, 1e3), 1)


@pytest.mark.parametrize(
    ("start", "names"), [(FailingStart, {"clarabel"}), (WrongStart, {"piqp", "clarabel"})]
)
def test_fallback_to_clarabel_when_the_start_fails(
    start: type, names: set[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    P, q, A, l, u = random_qp(3)
    monkeypatch.setattr(QP, "starter", start)
    res = QP(P, q, A).solve(l, u)
    assert res.status == "optimal" and res.solver in names
    assert res.kkt <= 1e-12
    _, f_ref = reference(P, q, A, l, u)
    assert abs(objective(P, q, res.v) - f_ref) <= 1e-8 * (1 + abs(f_ref))


def test_engine_answers_through_the_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    """A whole engine solve whose every cold start fails lands on the same answer."""
    problem = pressed_problem(60)
    expected = solve(problem)
    FailingStart.calls = 0
    monkeypatch.setattr(QP, "structured", False)  # every cold start from the starter
    monkeypatch.setattr(QP, "starter", FailingStart)
    got = solve(problem)
    assert FailingStart.calls > 0
    assert got.solver.kkt_residual <= 1e-12
    assert np.allclose(got.reproduction, expected.reproduction, atol=1e-9)
    for a, b in zip(got.constraints, expected.constraints, strict=True):
        assert a.id == b.id and abs(a.dual - b.dual) <= 1e-8 * (1 + abs(b.dual))


def test_infeasible_qp_gives_a_certificate() -> None:
    P = sp.csr_matrix(np.eye(2))
    q = np.zeros(2)
    A = sp.csr_matrix(np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))
    l = np.array([1.0, -INF, 1.0])
    u = np.array([INF, 1.0, INF])  # x0 >= 1, x1 >= 1, x0 + x1 <= 1
    res = QP(P, q, A).solve(l, u)
    assert res.status == "infeasible"
    y = res.certificate
    assert y is not None
    # Farkas: A'y = 0 and u'y+ - l'y- < 0
    assert np.abs(A.T @ y).max() <= 1e-3 * np.abs(y).max()  # an interior-point certificate
    support = np.where(y > 0, u, 0.0) @ np.maximum(y, 0) - np.where(y < 0, l, 0.0) @ np.maximum(
        -y, 0
    )
    assert support < 0


def test_infeasible_problem_names_its_constraints() -> None:
    problem = Problem(
        demonstrations=[Demonstration(points=[[0.0], [0.5], [1.0]])],
        nodes=3,
        constraints=[
            PointConstraint(id="a", node=1, center=[0.0], radius=0.1),
            PointConstraint(id="b", node=1, center=[1.0], radius=0.1),
        ],
        segment_clearance=False,
    )
    with pytest.raises(InfeasibleError) as info:
        solve(problem)
    assert set(info.value.constraints) == {"a", "b"}


def test_solve_without_is_the_relaxed_optimum() -> None:
    """Freeing one constraint's rows from the final answer (no new factorization) gives
    what a fresh solve of the relaxed QP gives."""
    rep = compile_problem(pressed_problem(20))  # few active rows: a range-space factor
    state = rep.reproduce()
    st = state.sol.structure
    qp = st.qp
    lo0, up0 = st.bounds(state.b)
    pos = st.specs.index(rep.c.point_specs[2])  # the via point
    freed = st.row_spec == pos
    lo, up = lo0.copy(), up0.copy()
    lo[freed], up[freed] = -INF, INF
    res = qp.solve_without(lo, up, freed, state.sol.qp.v, (lo0, up0))
    assert res is not None and res.status == "optimal"
    assert res.kkt <= KKT_TOL
    assert np.all(res.y[freed] == 0.0)
    fresh = QP(qp.P_full, qp.q, qp.A_csr, qp.flat, qp.var_node, qp.layout).solve(lo, up)
    assert fresh.kkt <= KKT_TOL
    nz = rep.c.n * rep.c.d
    assert np.abs(res.v[:nz] - fresh.v[:nz]).max() <= 1e-9 * (1 + np.abs(fresh.v).max())
    # not from an answer this QP made: refused, the caller solves instead
    assert qp.solve_without(lo, up, freed, state.sol.qp.v.copy()) is None
