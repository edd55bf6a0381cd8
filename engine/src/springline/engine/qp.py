"""One convex QP, min 1/2 v'Pv + q'v s.t. l <= Av <= u, solved to trustworthy duals.

OSQP with polishing at tight tolerances first (warm-started across re-solves), then a
KKT check of the answer; a tighter OSQP run and finally Clarabel when the check fails.
Duals follow OSQP's sign convention: y > 0 where the upper bound is active, y < 0 lower.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from . import kernel
from .compact import CompactFactor
from .errors import SolverFailedError, SolverTimeoutError
from .ipm import NodeLayout, StructuredIPM
from .polish import KKT, ActiveSet, FlatBlocks, L1Block, polish

INF = 1e30  # OSQP's infinity
KKT_TOL = 1e-11  # an exact (polished) answer; ADMM iterates alone never pass
KKT_LOOSE = 1e-8  # the last resort: an interior-point answer that no polish could sharpen
WARM_ROUNDS = 8  # active-set corrections from a warm start before the interior point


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


def kkt_residual(P, q, A, l, u, v: np.ndarray, y: np.ndarray, AT=None) -> float:
    """Largest scaled KKT violation: stationarity, feasibility, complementarity, sign
    (`AT`: A' when the caller holds it, saving a transpose per check). In the compiled
    kernel when it is available (the same arithmetic in two passes), else numpy."""
    lib = kernel.load()
    if lib is not None:
        fast = kernel.kkt_residual(lib, P, q, A, l, u, v, y, INF)
        if fast is not None:
            return fast
    return kkt_residual_numpy(P, q, A, l, u, v, y, AT)


def kkt_residual_numpy(P, q, A, l, u, v: np.ndarray, y: np.ndarray, AT=None) -> float:
    """kkt_residual in numpy (the reference for the compiled one)."""
    Av = A @ v
    scale_b = 1.0 + _finite_max(l, u)
    primal = float(np.max(np.maximum(Av - u, l - Av), initial=0.0)) / scale_b
    Pv = P @ v
    aty = (A.T if AT is None else AT) @ y
    scale_d = 1.0 + max(
        float(np.abs(q).max(initial=0)),
        float(np.abs(Pv).max(initial=0)),
        float(np.abs(aty).max(initial=0)),
    )
    dual = float(np.abs(Pv + q + aty).max(initial=0)) / scale_d
    upper_gap = np.where(u < INF / 2, u - Av, 0.0)
    lower_gap = np.where(l > -INF / 2, Av - l, 0.0)
    sign_bad = np.where(u >= INF / 2, np.maximum(y, 0), 0) + np.where(
        l <= -INF / 2, np.maximum(-y, 0), 0
    )
    comp = np.maximum(y, 0) * np.abs(upper_gap) + np.maximum(-y, 0) * np.abs(lower_gap)
    ymax = 1.0 + float(np.abs(y).max(initial=0))
    return max(
        primal,
        dual,
        float(comp.max(initial=0)) / (scale_b * ymax),
        float(sign_bad.max(initial=0)) / ymax,
    )


class QP:
    """A QP whose structure is fixed at construction; bounds (and q) change per solve."""

    def __init__(
        self,
        P: sp.csc_matrix,
        q: np.ndarray,
        A: sp.csc_matrix,
        blocks: list[L1Block] | FlatBlocks = (),
        var_node: np.ndarray | None = None,
        layout: NodeLayout | None = None,
    ) -> None:
        self.flat = blocks if isinstance(blocks, FlatBlocks) else FlatBlocks(list(blocks))
        self._blocks: list[L1Block] | None = None
        self.var_node = var_node  # node of each variable: KKT systems are banded in it
        self.layout = layout  # the elastic structure, for the interior-point start
        self._ipm: StructuredIPM | bool | None = None
        self._kkt: KKT | None = None
        self._P_upper: sp.csc_matrix | None = None
        self.P_full = P.tocsr()
        self.q = q
        self.A_csr = A.tocsr()
        self._A_csc: sp.csc_matrix | None = None
        self._AT: sp.spmatrix | None = None
        self._solver: osqp.OSQP | None = None
        self._setup_ms = 0.0
        self._warm: tuple[np.ndarray, np.ndarray] | None = None
        self.active: tuple[np.ndarray, ActiveSet] | None = None  # last polished v, its set
        self._check: kernel.KKTCheck | bool | None = None
        self._last_bounds: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def A(self) -> sp.csc_matrix:
        """A in CSC form, as OSQP takes it (built on first use)."""
        if self._A_csc is None:
            self._A_csc = self.A_csr.tocsc()
        return self._A_csc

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
        """The full KKT matrix, built on first use (polishing, homotopy)."""
        if self._kkt is None:
            m, n = self.A_csr.shape
            if m + n <= KKT.DENSE_MAX:  # small: a dense LU beats any structure
                self._kkt = KKT(self.P_full, self.A_csr)
            else:
                nz = self.layout.n_nodes * self.layout.dim if self.layout is not None else 0
                self._kkt = KKT(self.P_full, self.A_csr, self.var_node, self.flat, nz, self.layout)
        return self._kkt

    def ipm_start(
        self, l: np.ndarray, u: np.ndarray, z0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """A near-optimal (v, y) from the structured interior-point method, or None."""
        if self._ipm is None:
            try:
                self._ipm = (
                    StructuredIPM(self.layout, self.A_csr, self.flat, self.q)
                    if self.layout is not None
                    else False
                )
            except ValueError:
                self._ipm = False
        if self._ipm is False:
            return None
        return self._ipm.solve(l, u, z0)

    @property
    def P(self) -> sp.csc_matrix:
        """The upper triangle of P, as OSQP and Clarabel take it (built on first use)."""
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

    def _osqp(self, l: np.ndarray, u: np.ndarray) -> osqp.OSQP:
        if self._solver is None:
            t0 = time.perf_counter()
            s = osqp.OSQP()
            s.setup(
                self.P,
                self.q,
                self.A,
                l,
                u,
                verbose=False,
                polishing=True,
                eps_abs=1e-7,
                eps_rel=1e-7,
                eps_prim_inf=1e-7,
                eps_dual_inf=1e-7,
                max_iter=10000,
                polish_refine_iter=10,
                delta=1e-8,
                check_termination=10,
            )
            self._solver = s
            self._setup_ms = (time.perf_counter() - t0) * 1e3
        else:
            self._solver.update(l=l, u=u)
        return self._solver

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
        """Solve for bounds l, u.

        First an exact active-set solve from the previous answer of this QP (or `guess`;
        skipped when `active_set` is false, for a guess far from the answer); when that
        does not certify, the structured interior-point start and the exact polish; then
        OSQP (warm-started) and the polish; finally Clarabel and the polish. With `start`,
        the solve begins there and leaves the previous answer as this QP's warm start (a
        side question, such as the problem without one constraint).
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
        start = self._warm if self._warm is not None else guess
        setup_ms = solve_ms = 0.0
        if start is not None and active_set:
            t0 = time.perf_counter()
            # with the interior point behind it, a start that needs many corrections is
            # handed over early (each round is a factorization)
            rounds = WARM_ROUNDS if self.layout is not None else 60
            v, y, kkt = self._polish(l, u, *start, max_rounds=rounds)
            solve_ms = (time.perf_counter() - t0) * 1e3
            if kkt <= KKT_TOL:
                self._warm = (v, y)
                return QPResult(v, y, "optimal", "active-set", 0, 0.0, solve_ms, kkt)
        if self.layout is not None:
            t0 = time.perf_counter()
            z0 = start[0] if start is not None else np.zeros(self.n)
            found = self.ipm_start(l, u, z0)
            if found is not None:
                v, y, kkt = self._polish(l, u, *found)
                solve_ms += (time.perf_counter() - t0) * 1e3
                if kkt <= KKT_TOL:
                    self._warm = (v, y)
                    return QPResult(v, y, "optimal", "interior-point", 0, 0.0, solve_ms, kkt)
                start = (v, y)
        solver = self._osqp(l, u)
        setup_ms, self._setup_ms = self._setup_ms, 0.0
        if deadline is not None:
            solver.update_settings(time_limit=max(deadline - time.perf_counter(), 1e-3))
        if start is not None:
            solver.warm_start(x=start[0], y=start[1])
        t0 = time.perf_counter()
        res = solver.solve(raise_error=False)
        solve_ms += (time.perf_counter() - t0) * 1e3
        status = res.info.status
        if status in ("primal infeasible", "primal infeasible inaccurate"):
            cert = np.asarray(res.prim_inf_cert, dtype=float).copy()
            nan = np.full(self.n, np.nan)
            return QPResult(
                nan,
                np.zeros(len(l)),
                "infeasible",
                "osqp",
                res.info.iter,
                setup_ms,
                solve_ms,
                np.inf,
                cert,
            )
        if status == "run time limit reached":
            raise SolverTimeoutError("solver time limit reached")
        v = np.asarray(res.x, dtype=float).copy()
        y = np.asarray(res.y, dtype=float).copy()
        finite = bool(np.all(np.isfinite(v)) and np.all(np.isfinite(y)))
        kkt = self.kkt_check(l, u, v, y) if finite else np.inf
        if kkt > KKT_TOL and finite:
            t1 = time.perf_counter()
            v, y, kkt = self._polish(l, u, v, y)
            solve_ms += (time.perf_counter() - t1) * 1e3
        if kkt <= KKT_TOL:
            self._warm = (v, y)
            return QPResult(v, y, "optimal", "osqp", res.info.iter, setup_ms, solve_ms, kkt)
        fallback = self._clarabel(l, u, deadline)
        fallback.setup_ms += setup_ms
        fallback.solve_ms += solve_ms
        fallback.iterations += res.info.iter
        if fallback.status == "optimal":
            self._warm = (fallback.v, fallback.y)
        return fallback

    def kkt_check(self, l: np.ndarray, u: np.ndarray, v: np.ndarray, y: np.ndarray) -> float:
        """kkt_residual of (v, y) for this QP under bounds l, u (compiled when possible)."""
        if self._check is None:
            lib = kernel.load()
            self._check = (
                kernel.KKTCheck(lib, self.P_full, self.q, self.A_csr) if lib is not None else False
            )
        if self._check is not False:
            fast = self._check(l, u, v, y, INF)
            if fast is not None:
                return fast
        return kkt_residual_numpy(self.P_full, self.q, self.A_csr, l, u, v, y, self.AT)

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
        self, l: np.ndarray, u: np.ndarray, v: np.ndarray, y: np.ndarray, max_rounds: int = 60
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Exact active-set polish of (v, y); returns the better of the two answers."""
        out = polish(self.kkt, self.q, l, u, v, y, self.flat, max_rounds=max_rounds)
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

    def _clarabel(self, l: np.ndarray, u: np.ndarray, deadline: float | None) -> QPResult:
        """Interior-point fallback: Clarabel at tight tolerances, then the KKT check."""
        import clarabel

        t0 = time.perf_counter()
        eq = (u - l) <= 1e-14 * (1 + np.abs(u))
        up = ~eq & (u < INF / 2)
        lo = ~eq & (l > -INF / 2)
        A = self.A_csr
        blocks = [A[eq], A[up], -A[lo]]
        rhs = np.concatenate([u[eq], u[up], -l[lo]])
        Ac = sp.vstack(blocks, format="csc")
        cones = []
        if eq.any():
            cones.append(clarabel.ZeroConeT(int(eq.sum())))
        if up.any() or lo.any():
            cones.append(clarabel.NonnegativeConeT(int(up.sum() + lo.sum())))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
        settings.tol_ktratio = 1e-10
        settings.max_iter = 400
        if deadline is not None:
            settings.time_limit = max(deadline - time.perf_counter(), 1e-3)
        solver = clarabel.DefaultSolver(self.P, self.q, Ac, rhs, cones, settings)
        sol = solver.solve()
        ms = (time.perf_counter() - t0) * 1e3
        status = str(sol.status)
        if "Infeasible" in status and "Dual" not in status:
            z = np.asarray(sol.z)
            cert = np.zeros(len(l))
            cert[eq] = z[: eq.sum()]
            k = int(eq.sum())
            cert[up] += z[k : k + up.sum()]
            cert[lo] -= z[k + up.sum() :]
            return QPResult(
                np.full(self.n, np.nan),
                np.zeros(len(l)),
                "infeasible",
                "clarabel",
                sol.iterations,
                0.0,
                ms,
                np.inf,
                cert,
            )
        if "MaxTime" in status:
            raise SolverTimeoutError("solver time limit reached")
        z = np.asarray(sol.z)
        y = np.zeros(len(l))
        k = int(eq.sum())
        y[eq] = z[:k]
        y[up] += z[k : k + up.sum()]
        y[lo] -= z[k + up.sum() :]
        v = np.asarray(sol.x)
        v, y, kkt = self._polish(l, u, v, y)
        if not np.isfinite(kkt) or kkt > KKT_LOOSE:
            raise SolverFailedError(f"no solver met the KKT check (Clarabel: {status}, {kkt:.1e})")
        return QPResult(v, y, "optimal", "clarabel", sol.iterations, 0.0, ms, kkt)


def _finite_max(l: np.ndarray, u: np.ndarray) -> float:
    """Largest magnitude among the finite bounds (OSQP's 1e30 stands for infinity)."""
    b = np.abs(np.concatenate([l, u]))
    return float(b[b < 1e29].max(initial=0.0))
