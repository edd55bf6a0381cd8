"""The start of a cold solve: PIQP (a proximal interior-point QP solver), then the polish.

PIQP lands within about 1e-7 of the optimum in 10-20 iterations whatever the number of
constraints; that is close enough for the exact active-set polish (polish.py), which
then gives the exact answer and its duals. Rows with l = u go to PIQP as equalities
A x = b, rows with both bounds infinite (freed) are left out, every other row is a
two-sided inequality h_l <= G x <= h_u. One solver is set up per structure and pattern
of equalities and freed rows, then only its bounds are updated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import piqp
import scipy.sparse as sp

BIG = 1e29  # a bound at or beyond this is infinite (the QP's INF is 1e30)
MAX_ITER = 200


@dataclass
class Started:
    """What the start delivered: a near-optimal (v, y), or an infeasibility certificate."""

    status: str  # optimal | infeasible
    v: np.ndarray
    y: np.ndarray
    iterations: int
    certificate: np.ndarray | None = None


class StartFailed(Exception):
    """PIQP gave no usable answer (numerics, iteration limit): the caller falls back."""


class PiqpStart:
    """PIQP on one QP structure (P, q, A fixed; bounds l, u change per solve)."""

    def __init__(self, P_upper: sp.csc_matrix, q: np.ndarray, A: sp.csr_matrix) -> None:
        self.P = P_upper
        self.q = q
        self.A = A
        self._solver: piqp.SparseSolver | None = None
        self._pattern: bytes | None = None
        self._ineq: np.ndarray | None = None

    def _setup(self, eq: np.ndarray, free: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        ineq = np.flatnonzero(~eq & ~free)
        eqr = np.flatnonzero(eq)
        s = piqp.SparseSolver()
        st = s.settings
        st.verbose = False
        st.max_iter = MAX_ITER
        st.eps_abs = 1e-9
        st.eps_rel = 1e-10
        st.eps_duality_gap_abs = 1e-9
        st.eps_duality_gap_rel = 1e-10
        A_eq = self.A[eqr].tocsc() if len(eqr) else None
        G = self.A[ineq].tocsc() if len(ineq) else None
        s.setup(
            self.P,
            self.q,
            A_eq,
            u[eqr] if len(eqr) else None,
            G,
            _inf(l[ineq]) if len(ineq) else None,
            _inf(u[ineq]) if len(ineq) else None,
        )
        self._solver, self._ineq = s, ineq

    def solve(self, l: np.ndarray, u: np.ndarray) -> Started:
        """PIQP's answer for bounds l, u in the QP's sign convention (y > 0 where the upper
        bound is active, y < 0 at the lower); raises StartFailed when it has none."""
        eq = (u - l) <= 1e-14 * (1.0 + np.abs(u))
        free = (l <= -BIG) & (u >= BIG)
        pattern = np.packbits(eq).tobytes() + np.packbits(free).tobytes()
        if self._solver is None or pattern != self._pattern:
            self._setup(eq, free, l, u)
            self._pattern = pattern
        else:
            ineq = self._ineq
            eqr = np.flatnonzero(eq)
            kw = {}
            if len(eqr):
                kw["b"] = u[eqr]
            if len(ineq):
                kw["h_l"], kw["h_u"] = _inf(l[ineq]), _inf(u[ineq])
            self._solver.update(**kw)
        s = self._solver
        assert s is not None and self._ineq is not None
        status = s.solve()
        res = s.result
        m = len(l)
        y = np.zeros(m)
        eqr = np.flatnonzero(eq)
        if status == piqp.PIQP_PRIMAL_INFEASIBLE:
            if len(eqr):
                y[eqr] = res.y
            y[self._ineq] = np.asarray(res.z_u) - np.asarray(res.z_l)
            nan = np.full(len(self.q), np.nan)
            return Started("infeasible", nan, np.zeros(m), int(res.info.iter), y)
        if status != piqp.PIQP_SOLVED:
            raise StartFailed(str(status))
        v = np.array(res.x, dtype=float)
        if len(eqr):
            y[eqr] = res.y
        y[self._ineq] = np.asarray(res.z_u) - np.asarray(res.z_l)
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(y))):
            raise StartFailed("not finite")
        return Started("optimal", v, y, int(res.info.iter))


def _inf(b: np.ndarray) -> np.ndarray:
    """Bounds with the QP's 1e30 as PIQP's infinity."""
    return np.where(np.abs(b) >= BIG, np.copysign(np.inf, b), b)
