"""Exact u_upper by parametric active-set continuation (homotopy) in one structure.

Along b = radius + u of one constraint, the optimal (v, y) of the QP is piecewise affine;
on each piece its direction solves the KKT system of the current active set. Walk the
pieces (ratio tests: a multiplier reaching zero leaves, a row reaching its bound enters)
until the constraint's own multiplier reaches zero: that u is u_upper, exactly.
"""

from __future__ import annotations

import numpy as np

from .polish import ActiveSet, polish
from .qp import QP

MAX_EVENTS = 400


def u_upper_step(
    qp: QP,
    l: np.ndarray,
    u: np.ndarray,
    dl: np.ndarray,
    du: np.ndarray,
    v: np.ndarray,
    y: np.ndarray,
    target_rows: np.ndarray,
    *,
    l1_sum: bool,
) -> float | None:
    """Smallest s >= 0 with the target multiplier zero at bounds l + s dl, u + s du.

    `target_rows` are the rows whose multipliers make the constraint's dual (the sum row
    of an L1 block when `l1_sum`, else its bound rows, dual = sum |y|). Returns None when
    the walk cannot be certified (degenerate or singular): the caller then re-solves.
    """
    q, A, blocks = qp.q, qp.A_csr, qp.blocks
    out = polish(qp.kkt, q, l, u, v, y, blocks)
    if out is None:
        return None
    v, y, act = out
    upper, lower, keep = act.upper.copy(), act.lower.copy(), act.keep_var.copy()
    m, n = A.shape
    l, u = l.copy(), u.copy()
    eq = (u - l) <= 1e-14 * (1.0 + np.abs(u))
    sign = np.sign(y[target_rows]) if not l1_sum else np.ones(1)
    # the target's own bound rows open up as b grows: the side of each is its sign
    eq[target_rows] = False
    if not l1_sum:
        upper[target_rows] = y[target_rows] > 0
        lower[target_rows] = y[target_rows] < 0
    total = 0.0
    scale = 1.0 + float(np.abs(v).max(initial=0)) + float(np.abs(y).max(initial=0))
    tiny = 1e-13 * scale
    dropped = [b for b in blocks if not keep[b.t_cols[0]]]
    for _ in range(MAX_EVENTS):
        use = upper | lower
        for b in blocks:
            if not keep[b.t_cols[0]]:
                use[b.minus_rows] = use[b.plus_rows] = False
        rows = np.flatnonzero(use)
        cols = np.flatnonzero(keep)
        drhs = np.where(upper[rows], du[rows], dl[rows])
        sol = qp.kkt.solve(rows, cols, np.concatenate([np.zeros(len(cols)), drhs]))
        if sol is None:
            return None
        dv = np.zeros(n)
        dv[cols] = sol[: len(cols)]
        dy = np.zeros(m)
        dy[rows] = sol[len(cols) :]
        for b in dropped:
            dv[b.t_cols] = _sign_ahead(v[b.z_cols] - b.e, dv[b.z_cols]) * dv[b.z_cols]
        lam = float((sign * y[target_rows]).sum())
        dlam = float((sign * dy[target_rows]).sum())
        if lam <= tiny:
            return total
        s_target = lam / -dlam if dlam < -tiny * 1e-3 else np.inf
        steps = []  # (step, kind, index)
        # multipliers that would change sign
        others = use & ~eq
        others[target_rows] = False
        up_leave = others & upper & (dy < 0)
        lo_leave = others & lower & (dy > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            su = np.where(up_leave, -y / dy, np.inf)
            sl = np.where(lo_leave, -y / dy, np.inf)
        # inactive rows that would reach a bound
        Av, Adv = A @ v, A @ dv
        inactive = ~use
        for b in dropped:
            inactive[b.minus_rows] = inactive[b.plus_rows] = False
        rate_u = Adv - du
        rate_l = Adv - dl
        with np.errstate(divide="ignore", invalid="ignore"):
            eu = np.where(inactive & (u < 1e29) & (rate_u > 0), (u - Av) / rate_u, np.inf)
            el = np.where(inactive & (l > -1e29) & (rate_l < 0), (l - Av) / rate_l, np.inf)
        candidates = [
            (float(su.min(initial=np.inf)), "leave", int(np.argmin(su))),
            (float(sl.min(initial=np.inf)), "leave", int(np.argmin(sl))),
            (float(eu.min(initial=np.inf)), "enter_u", int(np.argmin(eu))),
            (float(el.min(initial=np.inf)), "enter_l", int(np.argmin(el))),
        ]
        # eliminated L1 balls: their sum row enters when sum |z - e| reaches b, and the
        # slope of that sum changes where some z_d - e_d crosses zero
        for bi, b in enumerate(dropped):
            g = v[b.z_cols] - b.e
            dg = dv[b.z_cols]
            with np.errstate(divide="ignore", invalid="ignore"):
                cross = np.where(g * dg < 0, -g / dg, np.inf)
            slack = u[b.sum_row] - float(np.abs(g).sum())
            rate = float((_sign_ahead(g, dg) * dg).sum()) - du[b.sum_row]
            hit = slack / rate if rate > 0 else np.inf
            candidates.append((max(hit, 0.0), "activate", bi))
            candidates.append((float(cross.min(initial=np.inf)), "cross", bi))
        steps = [c for c in candidates if np.isfinite(c[0])]
        s_event, kind, idx = min(steps, default=(np.inf, "", -1))
        if not np.isfinite(s_target) and not np.isfinite(s_event):
            return None
        if s_target <= s_event:
            return total + s_target
        if not np.isfinite(s_event):
            return None
        s_event = max(s_event, 0.0)
        v = v + s_event * dv
        y = y + s_event * dy
        l = l + s_event * dl
        u = u + s_event * du
        total += s_event
        if kind == "leave":
            upper[idx] = lower[idx] = False
            y[idx] = 0.0
        elif kind == "enter_u":
            upper[idx] = True
        elif kind == "enter_l":
            lower[idx] = True
        elif kind == "activate":
            b = dropped.pop(idx)
            keep[b.t_cols] = True
            g = v[b.z_cols] - b.e
            v[b.t_cols] = np.abs(g)
            tol = 1e-12 * (1.0 + np.abs(b.e))
            upper[b.minus_rows] = g >= -tol
            lower[b.plus_rows] = g <= tol
            upper[b.sum_row] = True
        # "cross": only the slope of an eliminated ball changes; walk on
    return None


def _sign_ahead(g: np.ndarray, dg: np.ndarray) -> np.ndarray:
    """Sign of g just ahead along dg (the sign of dg where g is exactly zero)."""
    return np.where(g != 0, np.sign(g), np.sign(dg))


__all__ = ["ActiveSet", "u_upper_step"]
