"""Exact active-set polishing: solve the KKT system of the guessed active set directly.

OSQP's own polishing regularises and fails on this method's degenerate problems (the
auxiliary variables of an inactive L1 ball are undetermined). Here those variables and
rows are removed from the reduced KKT system, the remaining active rows are solved
exactly, and the guess is corrected (wrong-sign multipliers released, violated rows
added) until the answer satisfies every KKT condition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla


@dataclass(frozen=True)
class L1Block:
    """Rows and columns of one L1 ball encoded with auxiliary t variables.

    z_d - t_d <= e_d (minus rows), z_d + t_d >= e_d (plus rows), sum t <= b (sum row).
    """

    z_cols: np.ndarray
    t_cols: np.ndarray
    minus_rows: np.ndarray
    plus_rows: np.ndarray
    sum_row: int
    e: np.ndarray


def polish(
    P: sp.csr_matrix,
    q: np.ndarray,
    A: sp.csr_matrix,
    l: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    y: np.ndarray,
    blocks: list[L1Block],
    *,
    max_rounds: int = 10,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Polished (v, y) from an approximate (v, y), or None when no consistent set is found."""
    m, n = A.shape
    scale = 1.0 + _finite_max(l, u)
    feas_tol = 1e-10 * scale
    Av = A @ v
    eq = (u - l) <= 1e-14 * (1.0 + np.abs(u))
    upper = eq | ((u < 1e29) & (u - Av < y))
    lower = ~eq & (l > -1e29) & (Av - l < -y)
    for blk in blocks:
        # judge the ball by its own geometry (t may lag behind z in an ADMM iterate)
        gap = v[blk.z_cols] - blk.e
        slack = u[blk.sum_row] - float(np.abs(gap).sum())
        centred = bool(np.all(np.abs(gap) <= 1e-9 * (1.0 + np.abs(blk.e))))
        upper[blk.sum_row] = not centred and slack < max(y[blk.sum_row], 0.0) + feas_tol
        _t_rows_from_gap(blk, v, upper, lower)
    for _ in range(max_rounds):
        keep_var = np.ones(n, dtype=bool)
        use = upper | lower
        for blk in blocks:
            if not upper[blk.sum_row]:
                keep_var[blk.t_cols] = False
                use[blk.minus_rows] = use[blk.plus_rows] = False
        act = np.flatnonzero(use)
        cols = np.flatnonzero(keep_var)
        rhs_b = np.where(upper[act], u[act], l[act])
        Aa = A[act][:, cols]
        K = sp.bmat([[P[cols][:, cols], Aa.T], [Aa, None]], format="csc")
        sol = _solve(K, np.concatenate([-q[cols], rhs_b]))
        if sol is None:
            return None
        v_new = np.zeros(n)
        v_new[cols] = sol[: len(cols)]
        y_new = np.zeros(m)
        y_new[act] = sol[len(cols) :]
        for blk in blocks:
            if not keep_var[blk.t_cols[0]]:
                v_new[blk.t_cols] = np.abs(v_new[blk.z_cols] - blk.e)
        Av_new = A @ v_new
        over = (Av_new - u > feas_tol) & ~use
        under = (l - Av_new > feas_tol) & ~use
        ytol = 1e-12 * (1.0 + float(np.abs(y_new).max(initial=0)))
        wrong = use & ~eq & ((upper & (y_new < -ytol)) | (lower & (y_new > ytol)))
        if not over.any() and not under.any() and not wrong.any():
            return v_new, y_new
        upper = (upper & ~wrong) | over
        lower = (lower & ~wrong) | under
        for blk in blocks:
            if over[blk.sum_row]:
                _t_rows_from_gap(blk, v_new, upper, lower)
        v = v_new
    return None


def _t_rows_from_gap(blk: L1Block, v: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> None:
    """Activity of a block's t rows from the sign of z - e (both when z = e)."""
    gap = v[blk.z_cols] - blk.e
    tol = 1e-9 * (1.0 + np.abs(blk.e))
    upper[blk.minus_rows] = gap >= -tol  # z - t <= e is tight when z >= e
    lower[blk.minus_rows] = False
    lower[blk.plus_rows] = gap <= tol  # z + t >= e is tight when z <= e
    upper[blk.plus_rows] = False


def _solve(K: sp.csc_matrix, rhs: np.ndarray) -> np.ndarray | None:
    """Solve the KKT system exactly (dense LU when small, sparse LU otherwise), refined once."""
    try:
        if K.shape[0] <= 150:
            Kd = K.toarray()
            lu, piv = sla.lu_factor(Kd, check_finite=False)
            d = np.abs(np.diag(lu))
            if d.min() <= 1e-13 * d.max():
                return None
            x = sla.lu_solve((lu, piv), rhs, check_finite=False)
            x = x + sla.lu_solve((lu, piv), rhs - Kd @ x, check_finite=False)
        else:
            f = spla.splu(K)
            x = f.solve(rhs)
            x = x + f.solve(rhs - K @ x)
        return x if np.all(np.isfinite(x)) else None
    except (RuntimeError, ValueError, np.linalg.LinAlgError):
        return None


def _finite_max(l: np.ndarray, u: np.ndarray) -> float:
    """Largest magnitude among the finite bounds (OSQP's 1e30 stands for infinity)."""
    b = np.abs(np.concatenate([l, u]))
    return float(b[b < 1e29].max(initial=0.0))
