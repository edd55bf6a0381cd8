"""The fallback when the PIQP start fails: Clarabel (an interior-point conic solver) at
tight tolerances; its answer then goes through the same polish and KKT check."""

from __future__ import annotations

import time

import clarabel
import numpy as np
import scipy.sparse as sp

from ..errors import SolverTimeoutError
from .start import Started

INF = 1e30


def clarabel_solve(
    P_upper: sp.csc_matrix,
    q: np.ndarray,
    A: sp.csr_matrix,
    l: np.ndarray,
    u: np.ndarray,
    deadline: float | None,
) -> Started:
    """Clarabel's answer (or infeasibility certificate) in the QP's sign convention."""
    eq = (u - l) <= 1e-14 * (1 + np.abs(u))
    up = ~eq & (u < INF / 2)
    lo = ~eq & (l > -INF / 2)
    Ac = sp.vstack([A[eq], A[up], -A[lo]], format="csc")
    rhs = np.concatenate([u[eq], u[up], -l[lo]])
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
    sol = clarabel.DefaultSolver(P_upper, q, Ac, rhs, cones, settings).solve()
    status = str(sol.status)
    z = np.asarray(sol.z)
    y = np.zeros(len(l))
    k, ku = int(eq.sum()), int(up.sum())
    y[eq] = z[:k]
    y[up] += z[k : k + ku]
    y[lo] -= z[k + ku :]
    if "Infeasible" in status and "Dual" not in status:
        nan = np.full(len(q), np.nan)
        return Started("infeasible", nan, np.zeros(len(l)), int(sol.iterations), y)
    if "MaxTime" in status:
        raise SolverTimeoutError("solver time limit reached")
    return Started("optimal", np.asarray(sol.x, dtype=float), y, int(sol.iterations))
