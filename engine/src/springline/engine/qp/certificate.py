"""The KKT certificate of an answer (v, y) to min 1/2 v'Pv + q'v s.t. l <= Av <= u.

Every answer the QP hands out has passed this check: stationarity Pv + q + A'y = 0,
feasibility, complementarity and the multipliers' signs (y > 0 only where the upper
bound can bind, y < 0 only at the lower), each scaled by the size of the data.
"""

from __future__ import annotations

import numpy as np

from . import ipm

INF = 1e30  # a bound at or beyond 1e30 in size is infinite


def kkt_residual(P, q, A, l, u, v: np.ndarray, y: np.ndarray, AT=None) -> float:
    """Largest scaled KKT violation: stationarity, feasibility, complementarity, sign
    (`AT`: A' when the caller holds it, saving a transpose per check). In the compiled
    kernel when it is installed and P, A are CSR matrices with 32-bit indices (the same
    arithmetic in two passes; NaN when anything is NaN), else `kkt_residual_numpy`."""
    kernel = ipm.kernel()
    if kernel is not None and _csr32(A) and _csr32(P) and all(map(_f64, (q, l, u, v, y))):
        return kernel.kkt_residual(
            A.indptr, A.indices, A.data, P.indptr, P.indices, P.data, q, l, u, v, y, INF
        )
    return kkt_residual_numpy(P, q, A, l, u, v, y, AT)


def _f64(a) -> bool:
    return isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous


def _csr32(M) -> bool:
    return (
        getattr(M, "format", None) == "csr"
        and M.indptr.dtype == np.int32
        and M.indices.dtype == np.int32
        and _f64(M.data)
    )


def kkt_residual_numpy(P, q, A, l, u, v: np.ndarray, y: np.ndarray, AT=None) -> float:
    """kkt_residual in numpy (any sparse format; the reference for the compiled one)."""
    Av = A @ v
    fin_u = u < INF / 2
    fin_l = l > -INF / 2
    scale_b = 1.0 + max(
        float(np.abs(u[fin_u]).max(initial=0.0)), float(np.abs(l[fin_l]).max(initial=0.0))
    )
    primal = float(np.max(np.maximum(Av - u, l - Av), initial=0.0)) / scale_b
    Pv = P @ v
    aty = (A.T if AT is None else AT) @ y
    scale_d = 1.0 + max(
        float(np.abs(q).max(initial=0)),
        float(np.abs(Pv).max(initial=0)),
        float(np.abs(aty).max(initial=0)),
    )
    Pv += q
    Pv += aty
    dual = float(np.abs(Pv).max(initial=0)) / scale_d
    yp = np.maximum(y, 0.0)
    ym = np.maximum(-y, 0.0)
    comp = yp * np.where(fin_u, np.abs(u - Av), 0.0) + ym * np.where(fin_l, np.abs(Av - l), 0.0)
    sign_bad = np.where(fin_u, 0.0, yp) + np.where(fin_l, 0.0, ym)
    ymax = 1.0 + float(np.abs(y).max(initial=0))
    return max(
        primal,
        dual,
        float(comp.max(initial=0)) / (scale_b * ymax),
        float(sign_bad.max(initial=0)) / ymax,
    )
