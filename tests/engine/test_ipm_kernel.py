"""The structured interior-point start: its compiled kernel is an extension module of the
package (built with the wheel, imported from the package's own directory, nothing compiled
or loaded at run time), its answers polish to the same exact optimum as PIQP's, its KKT
residual is the numpy one's, and without the extension the engine answers the same
through PIQP."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_linear_algebra import pressed_problem

from springline.engine import qp, solve
from springline.engine.api import compile_problem
from springline.engine.qp import KKT_TOL, QP, certificate, ipm

needs_kernel = pytest.mark.skipif(not ipm.available(), reason="the kernel is not built")


@needs_kernel
def test_kernel_is_an_extension_in_the_package_directory() -> None:
    mod = ipm.kernel()
    assert mod is not None
    path = Path(mod.__file__).resolve()
    assert path.parent == Path(qp.__file__).resolve().parent
    assert path.name.startswith("_ipm_kernel.") and path.suffix in (".so", ".pyd")
    assert mod.__spec__ is not None and mod.__spec__.name == "springline.engine.qp._ipm_kernel"
    assert mod.__spec__.origin is not None and Path(mod.__spec__.origin).resolve() == path


@needs_kernel
def test_kernel_refuses_arrays_of_the_wrong_size() -> None:
    mod = ipm.kernel()
    assert mod is not None
    z, s, w = np.zeros(6), np.ones(2), np.ones(2)
    args = [3, 2, 1, np.zeros(5), np.zeros(6), np.zeros(2, dtype=np.int64),
            np.zeros(4), np.ones(2), np.zeros(6, dtype=np.uint8), z, s, w,
            1e-8, 1.0, 1.0, 10]  # fmt: skip
    with pytest.raises(ValueError, match="abP"):
        mod.iterate(*args)
    args[3] = np.zeros(2 * 6)  # (k + 1) x n: right
    assert isinstance(mod.iterate(*args), int)
    args[5] = np.full(2, 7, dtype=np.int64)  # a node past the last
    with pytest.raises(ValueError, match="node"):
        mod.iterate(*args)
    args[5] = np.zeros(2, dtype=np.int64)
    with pytest.raises((ValueError, TypeError, BufferError)):
        mod.iterate(*args[:9], np.zeros(12)[::2], *args[10:])  # not contiguous


@needs_kernel
@pytest.mark.parametrize(("n", "d"), [(80, 2), (120, 3)])
def test_structured_start_polishes_to_the_piqp_answer(n: int, d: int) -> None:
    """Every obstacle constraint present (many L1 balls, one cold start): the interior
    point's answer, polished, is PIQP's exact optimum."""
    problem = pressed_problem(n, d)
    rep = compile_problem(problem)
    c = rep.c
    b = np.asarray(c.radii, dtype=float).copy()
    present = c.point_specs + sorted(int(s) for s in c.obstacle_specs.ravel())
    st = c.structure(present, b, ())
    lo, up = st.bounds(b)
    fresh = QP(st.qp.P_full, st.qp.q, st.qp.A_csr, st.qp.flat, st.qp.var_node, st.qp.layout)
    a = fresh.solve(lo, up)
    assert a.solver == "interior-point" and a.kkt <= KKT_TOL and a.iterations > 0
    other = QP(st.qp.P_full, st.qp.q, st.qp.A_csr, st.qp.flat, st.qp.var_node, st.qp.layout)
    other.structured = False
    b_res = other.solve(lo, up)
    assert b_res.solver == "piqp" and b_res.kkt <= KKT_TOL
    nz = c.n * c.d
    assert np.abs(a.v[:nz] - b_res.v[:nz]).max() <= 1e-9 * (1 + np.abs(a.v[:nz]).max())
    assert np.abs(a.y - b_res.y).max() <= 1e-7 * (1 + np.abs(a.y).max())


def test_engine_answers_the_same_without_the_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    """With the extension absent (as in a build without a C compiler) cold starts are
    PIQP's, and the answer is the same."""
    problem = pressed_problem(90, 3).model_copy(update={"prune": False})
    expected = solve(problem)
    monkeypatch.setattr(ipm, "_kernel", None)
    assert not ipm.available()
    got = solve(problem)
    assert got.solver.name in ("piqp", "active-set")
    if ipm.kernel() is None and expected.solver.name == "interior-point":
        assert got.solver.name == "piqp"
    assert got.solver.kkt_residual <= 1e-12
    assert np.allclose(got.reproduction, expected.reproduction, atol=1e-9)
    for x, y in zip(got.constraints, expected.constraints, strict=True):
        assert x.id == y.id and abs(x.dual - y.dual) <= 1e-8 * (1 + abs(y.dual))


@needs_kernel
@pytest.mark.parametrize("seed", range(4))
def test_compiled_kkt_residual_agrees_with_numpy(seed: int) -> None:
    """The certificate in C is the numpy one's arithmetic: on exact answers, on perturbed
    ones (every kind of violation) and on rows without bounds."""
    from test_qp import random_qp

    P, q, A, l, u = random_qp(seed, n=15, m=22)
    P, A = P.tocsr(), A.tocsr()
    res = QP(P, q, A).solve(l, u)
    rng = np.random.default_rng(seed)
    for v, y in [
        (res.v, res.y),
        (res.v + 1e-3 * rng.normal(size=len(res.v)), res.y),
        (res.v, res.y + rng.normal(size=len(res.y))),
        (rng.normal(size=len(res.v)), rng.normal(size=len(res.y))),
    ]:
        c = certificate.kkt_residual(P, q, A, l, u, v, y)
        ref = certificate.kkt_residual_numpy(P, q, A, l, u, v, y)
        assert c == pytest.approx(ref, rel=1e-12, abs=1e-300)
        # not CSR with 32-bit indices: the numpy path, the same number
        assert certificate.kkt_residual(P.tocsc(), q, A.tocsc(), l, u, v, y) == ref
    bad = res.v.copy()
    bad[0] = np.nan
    assert np.isnan(certificate.kkt_residual(P, q, A, l, u, bad, res.y))
    with pytest.raises(ValueError):
        certificate.kkt_residual(P, q, A, l[:-1], u[:-1], res.v, res.y[:-1])
