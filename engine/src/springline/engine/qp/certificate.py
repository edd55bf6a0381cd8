"""The KKT certificate of an answer (v, y) to min 1/2 v'Pv + q'v s.t. l <= Av <= u.

Every answer the QP hands out has passed this check: stationarity Pv + q + A'y = 0,
feasibility, complementarity and the multipliers' signs (y > 0 only where the upper
bound can bind, y < 0 only at the lower), each scaled by the size of the data.
"""

from __future__ import annotations

import numpy as np

INF = 1e30  # a bound at or beyond 1e30 in size is infinite


def kkt_residual(P, q, A, l, u, v: np.ndarray, y: np.ndarray, AT=None) -> float:
    """Largest scaled KKT violation: stationarity, feasibility, complementarity, sign
    (`AT`: A' when the caller holds it, saving a transpose per check)."""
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
