"""One convex QP, min 1/2 v'Pv + q'v s.t. l <= Av <= u, solved exactly, with its duals.

Every answer ends in the exact active-set polish (polish.py) and passes the KKT
certificate (certificate.py) at KKT_TOL. The start of the polish is the previous answer
of the same structure when there is one, else the structured interior point (ipm.py, when
its compiled kernel is installed and the QP has the method's node structure), else PIQP
(start.py); Clarabel (fallback.py) when PIQP fails. Duals follow one sign convention
(OSQP's): y > 0 where the upper bound is active, y < 0 at the lower.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import SolverFailedError, SolverTimeoutError
from .blocks import FlatBlocks, L1Block
from .certificate import INF, kkt_residual
from .compact import CompactFactor
from .fallback import clarabel_solve
from .ipm import StructuredIPM, available
from .kkt import KKT, ActiveSet
from .layout import NodeLayout
from .polish import polish
from .start import PiqpStart, Started, StartFailed

KKT_TOL = 1e-12  # an exact (polished) answer; interior-point iterates alone never pass
KKT_LOOSE = 1e-8  # the last resort: a Clarabel answer that no polish could sharpen
WARM_ROUNDS = 8  # active-set corrections from a warm start before the cold start
WARM_PATIENCE = 2  # ... and rounds without fewer offenders before it


@dataclass
class QPResult:
    """Primal v, dual y, and what it took."""

    v: np.ndarray
    y: np.ndarray
    status: str  # optimal | infeasible
    solver: str
    iterations: int
    setup_ms: float
    solve_ms: float
    kkt: float
    certificate: np.ndarray | None = None


class Start:
    """What a cold start must offer (PiqpStart; tests inject failing ones)."""

    def solve(self, l: np.ndarray, u: np.ndarray) -> Started:  # pragma: no cover - interface
        raise NotImplementedError


class QP:
    """A QP whose structure is fixed at construction; bounds change per solve.

    `solve(l, u)` gives the exact optimum and duals (or an infeasibility certificate);
    `solve_without` the optimum with some rows freed, from the last answer's own
    factorization; `kkt_check` the certificate of any (v, y). `blocks` describe the L1
    balls (auxiliary variables), `var_node` and `layout` the node structure that makes
    every reduced KKT system banded."""

    starter: Callable[[sp.csc_matrix, np.ndarray, sp.csr_matrix], Start] = PiqpStart
    structured = True  # try the structured interior point before the starter (if built)

    def __init__(
        self,
        P: sp.spmatrix,
        q: np.ndarray,
        A: sp.spmatrix,
        blocks: list[L1Block] | FlatBlocks = (),
        var_node: np.ndarray | None = None,
        layout: NodeLayout | None = None,
    ) -> None:
        self.flat = blocks if isinstance(blocks, FlatBlocks) else FlatBlocks(list(blocks))
        self._blocks: list[L1Block] | None = None
        self.var_node = var_node  # node of each variable: KKT systems are banded in it
        self.layout = layout  # the elastic structure (range-space solves)
        self._kkt: KKT | None = None
        self._P_upper: sp.csc_matrix | None = None
        self.P_full = P.tocsr()
        self.q = q
        self.A_csr = A.tocsr()
        self._AT: sp.spmatrix | None = None
        self._start: Start | None = None
        self._ipm: StructuredIPM | bool | None = None
        self._warm: tuple[np.ndarray, np.ndarray] | None = None
        self.active: tuple[np.ndarray, ActiveSet] | None = None  # last polished v, its set

    @property
    def AT(self) -> sp.spmatrix:
        """A' (a CSC view of A's CSR arrays), for the KKT checks (built on first use)."""
        if self._AT is None:
            self._AT = self.A_csr.T
        return self._AT

    @property
    def blocks(self) -> list[L1Block]:
        """The L1 balls one by one (made from the flat arrays on first use)."""
        if self._blocks is None:
            self._blocks = [self.flat.block(i) for i in range(self.flat.nb)]
        return self._blocks

    @property
    def kkt(self) -> KKT:
        """The full KKT matrix and its reduced factorizations, built on first use."""
        if self._kkt is None:
            m, n = self.A_csr.shape
            if m + n <= KKT.DENSE_MAX:  # small: a dense LU beats any structure
                self._kkt = KKT(self.P_full, self.A_csr)
            else:
                nz = self.layout.n_nodes * self.layout.dim if self.layout is not None else 0
                self._kkt = KKT(self.P_full, self.A_csr, self.var_node, self.flat, nz, self.layout)
        return self._kkt

    @property
    def P(self) -> sp.csc_matrix:
        """The upper triangle of P, as PIQP and Clarabel take it (built on first use)."""
        if self._P_upper is None:
            self._P_upper = sp.triu(self.P_full, format="csc")
        return self._P_upper

    @property
    def warm(self) -> bool:
        """Whether this QP has an answer of its own to start the next solve from."""
        return self._warm is not None

    @property
    def n(self) -> int:
        """Number of variables."""
        return self.P_full.shape[0]

    def solve(
        self,
        l: np.ndarray,
        u: np.ndarray,
        deadline: float | None = None,
        guess: tuple[np.ndarray, np.ndarray] | None = None,
        active_set: bool = True,
        *,
        start: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> QPResult:
        """The exact optimum for bounds l, u (or status `infeasible` with a certificate).

        First the exact polish from the previous answer of this QP (or `guess`; skipped
        when `active_set` is false, for a guess far from the answer); when that does not
        certify, PIQP's answer polished; when PIQP fails, Clarabel's. With `start`, the
        solve begins there and leaves the previous answer as this QP's warm start (a side
        question, such as the problem without one constraint).
        """
        if deadline is not None and time.perf_counter() > deadline:
            raise SolverTimeoutError("solver time limit reached")
        if start is not None:
            kept = self._warm, self.active
            self._warm = start
            try:
                return self.solve(l, u, deadline, active_set=active_set)
            finally:
                self._warm, self.active = kept
        l = np.maximum(l, -INF)
        u = np.minimum(u, INF)
        first = self._warm if self._warm is not None else guess
        solve_ms = 0.0
        if first is not None and active_set:
            t0 = time.perf_counter()
            # with a cold start behind it, a start that needs many corrections is handed
            # over early (each round is a factorization)
            v, y, kkt = self._polish(l, u, *first, max_rounds=WARM_ROUNDS, patience=WARM_PATIENCE)
            solve_ms = (time.perf_counter() - t0) * 1e3
            if kkt <= KKT_TOL:
                self._warm = (v, y)
                return QPResult(v, y, "optimal", "active-set", 0, 0.0, solve_ms, kkt)
        if self.structured and self.layout is not None:
            t0 = time.perf_counter()
            z0 = first[0] if first is not None else np.zeros(self.n)
            got = self._structured_start(l, u, z0)
            if got is not None:
                v, y, kkt = self._polish(l, u, got[0], got[1])
                solve_ms += (time.perf_counter() - t0) * 1e3
                if kkt <= KKT_TOL:
                    self._warm = (v, y)
                    return QPResult(v, y, "optimal", "interior-point", got[2], 0.0, solve_ms, kkt)
        t0 = time.perf_counter()
        name = "piqp"
        try:
            if self._start is None:
                self._start = type(self).starter(self.P, self.q, self.A_csr)
            found = self._start.solve(l, u)
        except StartFailed:
            found = None
        if found is None:  # the fallback
            name = "clarabel"
            found = clarabel_solve(self.P, self.q, self.A_csr, l, u, deadline)
        solve_ms += (time.perf_counter() - t0) * 1e3
        if found.status == "infeasible":
            nan = np.full(self.n, np.nan)
            y0 = np.zeros(len(l))
            return QPResult(
                nan, y0, "infeasible", name, found.iterations, 0.0, solve_ms, np.inf,
                found.certificate,
            )  # fmt: skip
        t0 = time.perf_counter()
        v, y, kkt = self._polish(l, u, found.v, found.y)
        solve_ms += (time.perf_counter() - t0) * 1e3
        if kkt > KKT_TOL and name == "piqp":  # polish failed from PIQP's answer: Clarabel
            name = "clarabel"
            t0 = time.perf_counter()
            found = clarabel_solve(self.P, self.q, self.A_csr, l, u, deadline)
            if found.status == "optimal":
                v2, y2, kkt2 = self._polish(l, u, found.v, found.y)
                if kkt2 < kkt:
                    v, y, kkt = v2, y2, kkt2
            solve_ms += (time.perf_counter() - t0) * 1e3
        if not np.isfinite(kkt) or kkt > KKT_LOOSE:
            raise SolverFailedError(f"no solver met the KKT check ({name}: {kkt:.1e})")
        self._warm = (v, y)
        return QPResult(v, y, "optimal", name, found.iterations, 0.0, solve_ms, kkt)

    def _structured_start(
        self, l: np.ndarray, u: np.ndarray, z0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, int] | None:
        """(v, y, iterations) from the structured interior point, or None (no compiled
        kernel, a QP without the node structure, no convergence)."""
        if self._ipm is None:
            self._ipm = False
            if available() and self.layout is not None:
                with contextlib.suppress(ValueError):  # not the node structure: PIQP
                    self._ipm = StructuredIPM(self.layout, self.A_csr, self.flat, self.q)
        if self._ipm is False:
            return None
        return self._ipm.solve(l, u, z0)

    def kkt_check(self, l: np.ndarray, u: np.ndarray, v: np.ndarray, y: np.ndarray) -> float:
        """The KKT certificate's residual of (v, y) for this QP under bounds l, u."""
        return kkt_residual(self.P_full, self.q, self.A_csr, l, u, v, y, self.AT)

    def exact(
        self, l: np.ndarray, u: np.ndarray, v: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, ActiveSet] | None:
        """(v, y) polished exactly, with its active set (that of the last answer when `v` is
        it), or None: the start of a homotopy walk."""
        known = self.active[1] if self.active is not None and self.active[0] is v else None
        return polish(self.kkt, self.q, l, u, v, y, self.flat, start=known)

    def kkt_solve(self, rows: np.ndarray, cols: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
        """Solve the reduced KKT system of an active set (rows, kept columns); None when it
        is singular. Factorizations are cached per active set."""
        return self.kkt.solve(rows, cols, rhs)

    def solve_without(
        self,
        l: np.ndarray,
        u: np.ndarray,
        freed: np.ndarray,
        v: np.ndarray,
        bounds: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> QPResult | None:
        """The optimum for bounds l, u, where they differ from the last answer `v` only by
        freeing the rows `freed`: that answer's active set less those rows, solved through
        its own factorization with them deleted (no new one). None unless this QP's last
        polish made `v`, its factorization allows the deletion, and the result passes the
        KKT check (then no constraint the deletion ignored is violated, no multiplier has
        the wrong sign: it is the optimum). `bounds`: those of `v`'s own problem, so that
        several deletions from one answer share the reduction of its right-hand side."""
        if self.active is None or self.active[0] is not v:
            return None
        t0 = time.perf_counter()
        active = self.active[1]
        factor = self.kkt.cached(active)
        if not isinstance(factor, CompactFactor):
            return None
        rows, cols = factor.rows, factor.cols
        l0, u0 = bounds if bounds is not None else (l, u)
        rhs = np.concatenate([-self.q[cols], np.where(active.upper[rows], u0[rows], l0[rows])])
        x = factor.relaxed(rhs, freed[rows])
        if x is None:
            return None
        m, n = self.A_csr.shape
        v_new = np.zeros(n)
        v_new[cols] = x[: len(cols)]
        y_new = np.zeros(m)
        y_new[rows] = x[len(cols) :]
        y_new[freed] = 0.0
        F = self.flat
        if F.nb:  # balls out of the active set (or freed) take t = |z - e|
            off = ~(active.upper & ~freed)[F.sums][F.seg]
            v_new[F.t[off]] = np.abs(v_new[F.z[off]] - F.e[off])
        kkt = self.kkt_check(l, u, v_new, y_new)
        if not kkt <= KKT_TOL:
            return None
        ms = (time.perf_counter() - t0) * 1e3
        return QPResult(v_new, y_new, "optimal", "active-set", 0, 0.0, ms, kkt)

    def _polish(
        self,
        l: np.ndarray,
        u: np.ndarray,
        v: np.ndarray,
        y: np.ndarray,
        max_rounds: int = 60,
        patience: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Exact active-set polish of (v, y); returns the better of the two answers."""
        out = polish(
            self.kkt, self.q, l, u, v, y, self.flat, max_rounds=max_rounds, patience=patience
        )
        if out is not None:
            after = self.kkt_check(l, u, out[0], out[1])
            if after <= KKT_TOL:
                self.active = (out[0], out[2])
                return out[0], out[1], after
        before = self.kkt_check(l, u, v, y)
        if out is None or after >= before:
            return v, y, before
        self.active = (out[0], out[2])
        return out[0], out[1], after
