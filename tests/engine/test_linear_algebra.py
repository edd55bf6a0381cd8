"""The engine's structured linear algebra against plain dense algebra and an independent
solver: banded and eliminated KKT factorizations, and the PIQP start.

Each reduced KKT system is taken from a real solve (its active set), then solved three
ways: the eliminated factorization (L1 balls' t variables substituted out), the banded LU
in node order, and numpy's dense solve of the same matrix; the three must agree. The
PIQP start must land close enough for the exact polish, and the engine's answer on
problems whose lazy rounds add many constraints at once (the cold-start path) must match
cvxpy + Clarabel.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import _reference as ref

from springline.engine import model as model_mod
from springline.engine import solve
from springline.engine.api import compile_problem
from springline.engine.qp import KKT_TOL, QP, ipm, kkt_residual
from springline.engine.qp import kkt as polish_mod
from springline.engine.qp.banded import BandedFactor
from springline.engine.qp.compact import CompactFactor
from springline.engine.qp.start import PiqpStart
from springline.schemas import Demonstration, PointConstraint, Problem, SphereObstacle


def pressed_problem(n: int, d: int = 3, *, via_radius: float = 0.01, bend: float = 0.0) -> Problem:
    """Pinned ends, a via point, and a ball under the first crest that many nodes press on."""
    s = np.linspace(0.0, 1.0, n)
    cols = [s, 0.3 * np.sin(2 * np.pi * s), 0.2 * np.cos(np.pi * s)][:d]
    demo = np.column_stack(cols)
    centre = np.array([0.25, 0.3 - 0.1, 0.2 * np.cos(np.pi * 0.25)])[:d]
    via = demo[(3 * n) // 4].copy()
    via[1] -= 0.05
    return Problem(
        demonstrations=[Demonstration(points=demo.tolist())],
        stretch=0.05 * n,
        bend=bend,
        constraints=[
            PointConstraint(id="start", node=0, center=demo[0].tolist()),
            PointConstraint(id="goal", node=-1, center=demo[-1].tolist()),
            PointConstraint(id="via", node=(3 * n) // 4, center=via.tolist(), radius=via_radius),
        ],
        obstacles=[SphereObstacle(id="ball", center=centre.tolist(), radius=0.08)],
        segment_clearance=False,
        confidence=False,
    )


def captured_systems(problem: Problem) -> list[tuple[polish_mod.KKT, np.ndarray, np.ndarray]]:
    """Every reduced KKT system (kkt, rows, cols) factored while solving `problem`."""
    seen: list[tuple[polish_mod.KKT, np.ndarray, np.ndarray]] = []
    original = polish_mod.KKT._factor

    def spy(self, rows, cols):
        seen.append((self, rows.copy(), cols.copy()))
        return original(self, rows, cols)

    polish_mod.KKT._factor = spy
    try:
        compile_problem(problem).reproduce()
    finally:
        polish_mod.KKT._factor = original
    return seen


def dense_reduced(kkt: polish_mod.KKT, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The reduced KKT matrix [[P_cc, A_rc'], [A_rc, 0]] as a dense array."""
    P = kkt.P.toarray()[np.ix_(cols, cols)]
    A = kkt.A.toarray()[np.ix_(rows, cols)]
    m = len(rows)
    return np.block([[P, A.T], [A, np.zeros((m, m))]])


@pytest.mark.parametrize("bend", [0.0, 0.5])
def test_factorizations_agree_with_dense_solve(bend: float) -> None:
    systems = captured_systems(pressed_problem(90, bend=bend))
    assert systems, "the solve factored no system"
    rng = np.random.default_rng(7)
    kinds = set()
    for kkt, rows, cols in systems:
        band = kkt._banded()  # the full system in node order, built on first use
        if band is None:
            continue  # a small system: the dense LU is used, nothing structured to check
        K = dense_reduced(kkt, rows, cols)
        rhs = rng.standard_normal(K.shape[0])
        exact = np.linalg.solve(K, rhs)
        scale = 1.0 + float(np.abs(exact).max())
        compact = kkt._compact.factor(rows, cols) if kkt._compact is not None else None
        if compact is not None and compact.lu is not None:
            kinds.add("compact")
            x = compact.solve(rhs)
            assert x is not None
            assert np.abs(x - exact).max() <= 1e-8 * scale
        idx = np.concatenate([cols, kkt.n + rows])
        banded = band.factor(idx)
        assert isinstance(banded, BandedFactor)
        kinds.add("banded")
        x = banded.solve(rhs)
        assert x is not None
        assert np.abs(x - exact).max() <= 1e-8 * scale
        assert banded.k < 0.5 * len(idx), "node order should give a narrow band"
    assert kinds == {"compact", "banded"}


def test_singular_system_is_refused() -> None:
    """Two pinned rows on one coordinate make the reduced system singular: every
    factorization must say so rather than return an answer."""
    problem = pressed_problem(30)
    rep = compile_problem(problem)
    state = rep.reproduce()
    qp = state.sol.structure.qp
    kkt = qp.kkt
    A = kkt.A
    eq_rows = np.flatnonzero(np.diff(A.indptr) == 1)[:1]  # a one-entry (bound) row
    rows = np.concatenate([eq_rows, eq_rows])  # the same row twice: dependent
    cols = np.arange(kkt.n)
    rhs = np.ones(len(cols) + len(rows))
    f = kkt._factor(rows, cols)
    assert f is None or f.solve(rhs) is None


def test_piqp_start_is_polished_to_an_exact_answer() -> None:
    problem = pressed_problem(150)
    rep = compile_problem(problem)
    c = rep.c
    b = np.asarray(c.radii, dtype=float).copy()
    present = c.point_specs + sorted(int(s) for s in c.obstacle_specs.ravel())
    st = c.structure(present, b, ())
    lo, up = st.bounds(b)
    found = PiqpStart(st.qp.P, st.qp.q, st.qp.A_csr).solve(lo, up)
    assert found.status == "optimal"
    v, y = found.v, found.y
    loose = kkt_residual(st.qp.P_full, st.qp.q, st.qp.A_csr, lo, up, v, y)
    assert loose <= 1e-6, loose
    v2, _, exact = st.qp._polish(lo, up, v, y)
    assert exact <= KKT_TOL
    nz = c.n * c.d  # positions (an inactive ball's t is anywhere above |z - e| before)
    assert np.abs(v2[:nz] - v[:nz]).max() <= 1e-5 * (1.0 + np.abs(v2[:nz]).max())


@pytest.mark.parametrize("start", ["interior-point", "piqp"])
@pytest.mark.parametrize(("n", "d"), [(60, 2), (40, 3), (90, 3)])
def test_many_new_constraints_round_agrees_with_reference(
    n: int, d: int, start: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A lazy round that adds many obstacle constraints (a cold start: the structured
    interior point when its kernel is built, else PIQP) gives the reference answer, pruned
    and unpruned."""
    if start == "interior-point" and not ipm.available():
        pytest.skip("the compiled interior-point kernel is not built")
    monkeypatch.setattr(QP, "structured", start == "interior-point")
    monkeypatch.setattr(model_mod, "MANY_NEW_ROWS", 0)  # every added round counts as many
    problem = pressed_problem(n, d)
    rep = solve(problem)
    assert len(rep.critical) >= 6, "the fixture should press on many nodes"
    assert rep.solver.name == start, f"the round should start from {start}"
    assert rep.solver.kkt_residual <= 1e-12
    res = ref.solve(problem)
    assert ref.compare(problem, rep, res) == []
    unpruned = problem.model_copy(update={"prune": False})
    assert ref.compare(unpruned, solve(unpruned), res) == []


def test_compact_factor_used_in_polish() -> None:
    """The eliminated factorization is the one the polish actually runs on these problems."""
    used: list[type] = []
    original = polish_mod.KKT._factor

    def spy(self, rows, cols):
        f = original(self, rows, cols)
        used.append(type(f))
        return f

    polish_mod.KKT._factor = spy
    try:
        solve(pressed_problem(80))
    finally:
        polish_mod.KKT._factor = original
    assert CompactFactor in used


def test_projected_zero_gaps_match_the_l1_projection() -> None:
    """The polish's first guess for a ball the point lies outside of: the dimensions that
    the Euclidean projection onto the L1 ball zeroes, here against the projection computed
    ball by ball (sort, threshold where the excess gaps sum to the radius)."""
    from springline.engine.qp.blocks import FlatBlocks, projected_zero_gaps

    rng = np.random.default_rng(3)
    for _ in range(500):
        nb = int(rng.integers(1, 6))
        sizes = rng.integers(1, 5, size=nb)
        seg = np.repeat(np.arange(nb), sizes)
        nf = len(seg)
        e = rng.normal(size=nf)
        v = np.zeros(2 * nf)
        v[:nf] = e + rng.normal(size=nf) * (rng.random(nf) < 0.8)
        F = FlatBlocks.from_arrays(
            np.arange(nf), np.arange(nf) + nf, e, np.arange(nf), np.arange(nf) + nf, seg,
            np.arange(nb) + 2 * nf,
        )  # fmt: skip
        b = rng.random(nb) * 2
        expected = np.zeros(nf, dtype=bool)
        for i in range(nb):
            idx = np.flatnonzero(seg == i)
            a = np.abs(v[idx] - e[idx])
            if a.sum() <= b[i] + F.tol_ball[i]:
                continue
            srt = np.sort(a)[::-1]
            ks = np.arange(1, len(srt) + 1)
            rho = int(np.max(ks[srt - (np.cumsum(srt) - b[i]) / ks > 0]))
            lam = (np.cumsum(srt)[rho - 1] - b[i]) / rho
            projected = np.sign(v[idx] - e[idx]) * np.maximum(a - lam, 0.0)
            assert abs(np.abs(projected).sum() - b[i]) <= 1e-9 * (1 + b[i])
            expected[idx] = projected == 0.0
        np.testing.assert_array_equal(projected_zero_gaps(F, v, b), expected)
