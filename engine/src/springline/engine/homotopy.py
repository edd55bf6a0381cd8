"""Parametric active-set continuation (homotopy) along one constraint's perturbation.

Along b = radius + u of one constraint, the optimal (v, y) of the QP is piecewise affine
in u; on each piece its direction solves the KKT system of the current active set. The
walk follows the pieces (ratio tests: a multiplier reaching zero leaves, a row reaching
its bound enters, an eliminated L1 ball reaching its radius is restored) and yields
them, so u_upper (where the constraint's own multiplier reaches zero) and a whole
sensitivity sweep come out exactly, at the cost of one KKT solve per piece.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .qp import QP, FlatBlocks

MAX_EVENTS = 400


@dataclass(frozen=True)
class Piece:
    """On s in [s0, s1]: v(s) = v + (s - s0) dv, y(s) = y + (s - s0) dy; `end` says what
    ends it (`target` when the constraint's own multiplier reaches zero there)."""

    s0: float
    s1: float
    v: np.ndarray
    dv: np.ndarray
    y: np.ndarray
    dy: np.ndarray
    end: str

    def at(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Primal and dual at step s of this piece."""
        t = s - self.s0
        return self.v + t * self.dv, self.y + t * self.dy


class WalkFailed(Exception):
    """The walk cannot be certified (a singular or cycling active set): re-solve instead."""


def walk(
    qp: QP,
    l: np.ndarray,
    u: np.ndarray,
    dl: np.ndarray,
    du: np.ndarray,
    v: np.ndarray,
    y: np.ndarray,
    target_rows: np.ndarray,
    *,
    s_max: float = np.inf,
    max_events: int = MAX_EVENTS,
) -> Iterator[Piece]:
    """Pieces of the optimal path for bounds l + s dl, u + s du, s from 0 to s_max.

    (v, y) must be optimal at s = 0. `target_rows` carry the perturbed constraint's
    multiplier (the sum row of its L1 block, or its bound rows). Raises WalkFailed.
    """
    A, blocks = qp.A_csr, qp.blocks
    out = qp.exact(l, u, v, y)
    if out is None:
        raise WalkFailed("no exact start")
    v, y, act = out
    upper, lower, keep = act.upper.copy(), act.lower.copy(), act.keep_var.copy()
    m, n = A.shape
    l, u = l.copy(), u.copy()
    eq = (u - l) <= 1e-14 * (1.0 + np.abs(u))
    moving = (dl != 0) | (du != 0)
    eq[moving] = False  # rows whose bounds move are not equalities along the walk
    for r in np.flatnonzero(moving & (upper | lower)):
        upper[r], lower[r] = y[r] > 0 or (y[r] == 0 and upper[r]), y[r] < 0
    total = 0.0
    scale = 1.0 + float(np.abs(v).max(initial=0)) + float(np.abs(y).max(initial=0))
    tiny = 1e-13 * scale
    dropped = [b for b in blocks if not keep[b.t_cols[0]]]
    flat = FlatBlocks(dropped)
    sign_rows = _sign_rows(flat, m)  # the sign rows of the eliminated balls
    for _ in range(max_events):
        use = (upper | lower) & ~sign_rows
        rows = np.flatnonzero(use)
        cols = np.flatnonzero(keep)
        drhs = np.where(upper[rows], du[rows], dl[rows])
        sol = qp.kkt_solve(rows, cols, np.concatenate([np.zeros(len(cols)), drhs]))
        if sol is None:
            raise WalkFailed("singular active set")
        dv = np.zeros(n)
        dv[cols] = sol[: len(cols)]
        dy = np.zeros(m)
        dy[rows] = sol[len(cols) :]
        g_all, dg_all = v[flat.z] - flat.e, dv[flat.z]
        ahead = _sign_ahead(g_all, dg_all)
        dv[flat.t] = ahead * dg_all
        if not (np.abs(dv).max(initial=0) > 0 or np.abs(dy).max(initial=0) > 0):
            yield Piece(total, np.inf, v, dv, y, dy, "end")
            return
        ty = y[target_rows]
        lam = float(np.abs(ty).sum())
        dlam = float((_sign_ahead(ty, dy[target_rows]) * dy[target_rows]).sum())
        candidates = []  # (step, priority, kind, index): the target wins ties
        # a box (several bound rows) releases its rows one by one, each like any other row;
        # a single row (or an L1 ball's sum row) is the target itself
        several = len(target_rows) > 1
        if use[target_rows].any() and lam <= tiny and total > 0:
            candidates.append((0.0, 0, "target", -1))
        elif lam > tiny and dlam < 0 and not several:
            candidates.append((lam / -dlam, 0, "target", -1))
        others = use & ~eq
        if not several:
            others[target_rows] = False
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            su = np.where(others & upper & (dy < 0), -y / dy, np.inf)
            sl = np.where(others & lower & (dy > 0), -y / dy, np.inf)
            Av, Adv = A @ v, A @ dv
            inactive = ~use & ~sign_rows
            rate_u, rate_l = Adv - du, Adv - dl
            eu = np.where(inactive & (u < 1e29) & (rate_u > 0), (u - Av) / rate_u, np.inf)
            el = np.where(inactive & (l > -1e29) & (rate_l < 0), (l - Av) / rate_l, np.inf)
        for arr, kind in ((su, "leave"), (sl, "leave"), (eu, "enter_u"), (el, "enter_l")):
            i = int(np.argmin(arr)) if len(arr) else 0
            if len(arr) and np.isfinite(arr[i]):
                candidates.append((max(float(arr[i]), 0.0), 1, kind, i))
        if dropped:
            nb = len(dropped)
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                cross = np.where(g_all * dg_all < 0, -g_all / dg_all, np.inf)
                slack = u[flat.sums] - np.bincount(flat.seg, np.abs(g_all), minlength=nb)
                rate = np.bincount(flat.seg, ahead * dg_all, minlength=nb) - du[flat.sums]
                hit = np.where(rate > 0, np.maximum(slack / rate, 0.0), np.inf)
            bi = int(np.argmin(hit))
            if np.isfinite(hit[bi]):
                candidates.append((float(hit[bi]), 1, "activate", bi))
            c = float(cross.min(initial=np.inf))
            if np.isfinite(c):
                candidates.append((c, 2, "cross", -1))
        step, _, kind, idx = min(candidates, default=(np.inf, 9, "end", -1))
        if several and kind == "leave" and idx in target_rows and use[target_rows].sum() == 1:
            kind = "target"  # the box's last active row leaves: the constraint is inactive
        if total + step >= s_max:
            yield Piece(total, s_max, v, dv, y, dy, "end")
            return
        yield Piece(total, total + step, v, dv, y, dy, kind)
        if not np.isfinite(step):
            return
        v, y = v + step * dv, y + step * dy
        l, u = l + step * dl, u + step * du
        total += step
        if kind == "target":
            upper[target_rows] = lower[target_rows] = False
            y[target_rows] = 0.0
        elif kind == "leave":
            upper[idx] = lower[idx] = False
            y[idx] = 0.0
        elif kind == "enter_u":
            upper[idx] = True
        elif kind == "enter_l":
            lower[idx] = True
        elif kind == "activate":
            b = dropped.pop(idx)
            flat = FlatBlocks(dropped)
            sign_rows = _sign_rows(flat, m)
            keep[b.t_cols] = True
            g = v[b.z_cols] - b.e
            v[b.t_cols] = np.abs(g)
            tol = 1e-12 * (1.0 + np.abs(b.e))
            upper[b.minus_rows] = g >= -tol
            lower[b.plus_rows] = g <= tol
            upper[b.sum_row] = True
        # "cross": only the slope of an eliminated ball changes; walk on
    raise WalkFailed("too many events")


def u_upper_step(
    qp: QP,
    l: np.ndarray,
    u: np.ndarray,
    dl: np.ndarray,
    du: np.ndarray,
    v: np.ndarray,
    y: np.ndarray,
    target_rows: np.ndarray,
    max_events: int = MAX_EVENTS,
) -> tuple[float, np.ndarray] | None:
    """Smallest s >= 0 at which the target multiplier is zero, with the primal there (None:
    not certified within `max_events` pieces)."""
    if float(np.abs(y[target_rows]).sum()) == 0.0:
        return 0.0, v
    try:
        for piece in walk(qp, l, u, dl, du, v, y, target_rows, max_events=max_events):
            if piece.end == "target" or (piece.end == "end" and np.isfinite(piece.s1)):
                return piece.s1, piece.at(piece.s1)[0]
            if piece.end == "end":
                return None
    except WalkFailed:
        return None
    return None


def _sign_rows(flat: FlatBlocks, m: int) -> np.ndarray:
    """Mask of the sign rows (z - t <= e, z + t >= e) of these balls among m rows."""
    out = np.zeros(m, dtype=bool)
    out[flat.minus] = True
    out[flat.plus] = True
    return out


def _sign_ahead(g: np.ndarray, dg: np.ndarray) -> np.ndarray:
    """Sign of g just ahead along dg (the sign of dg where g is exactly zero)."""
    return np.where(g != 0, np.sign(g), np.sign(dg))
