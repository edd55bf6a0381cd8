"""Exact active-set polishing: solve the KKT system of the guessed active set directly.

A start (an interior-point answer, a previous answer) is close to the optimum but not
exact. Here the auxiliary variables and rows of inactive L1 balls (undetermined) are
removed from the reduced KKT system, the remaining active rows are solved exactly, and
the guess is corrected (wrong-sign multipliers released, violated rows added) until the
answer satisfies every KKT condition: the exact duals come from this step.
"""

from __future__ import annotations

import numpy as np

from .blocks import FlatBlocks, L1Block, projected_zero_gaps
from .kkt import KKT, ActiveSet, finite_max


def polish(
    kkt: KKT,
    q: np.ndarray,
    l: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    y: np.ndarray,
    blocks: list[L1Block] | FlatBlocks,
    *,
    max_rounds: int = 60,
    start: ActiveSet | None = None,
    patience: int | None = None,
) -> tuple[np.ndarray, np.ndarray, ActiveSet] | None:
    """Polished (v, y) and its active set from an approximate (v, y) (or from the active
    set `start`, known to be that of v), or None. `patience`: rounds without fewer
    offenders tolerated before giving up (a warm attempt with a cold start behind it:
    a start that stops improving is far from the answer, and each round is a
    factorization)."""
    F = blocks if isinstance(blocks, FlatBlocks) else FlatBlocks(blocks)
    A = kkt.A
    m, n = A.shape
    scale = 1.0 + finite_max(l, u)
    feas_tol = 1e-12 * scale  # below the acceptance test (qp.KKT_TOL)
    Av = A @ v
    eq = (u - l) <= 1e-14 * (1.0 + np.abs(u))
    upper = eq | ((u < 1e29) & (u - Av < y))
    lower = ~eq & (l > -1e29) & (Av - l < -y)
    if start is not None:
        upper, lower = start.upper.copy(), start.lower.copy()
    elif F.nb:
        # judge each ball by its own geometry (t may lag behind z in an ADMM iterate)
        gap = np.abs(v[F.z] - F.e)
        slack = u[F.sums] - np.bincount(F.seg, weights=gap, minlength=F.nb)
        centred = np.bincount(F.seg, weights=gap > F.tol, minlength=F.nb) == 0
        upper[F.sums] = ~centred & (slack < np.maximum(y[F.sums], 0.0) + feas_tol)
        F.t_rows_from_gap(v, upper, lower)
        # a ball the point lies outside of: the dimensions its projection zeroes get both
        # sign rows (the optimum of an L1 ball is typically on such a face)
        both = projected_zero_gaps(F, v, u[F.sums])
        upper[F.minus[both]] = True
        lower[F.plus[both]] = True
    seen: set[bytes] = set()
    careful = False  # after a cycle: change one row per round (the worst offender)
    best, stale = 1 << 62, 0  # fewest offenders so far, rounds without fewer
    for _ in range(max_rounds):
        key = np.packbits(upper).tobytes() + np.packbits(lower).tobytes()
        if key in seen:
            if careful:
                return None  # the guesses cycle even one at a time: leave it to the solvers
            careful = True
        seen.add(key)
        keep_var = np.ones(n, dtype=bool)
        use = upper | lower
        off = ~upper[F.sums][F.seg]  # flat entries of balls left out (sum row inactive)
        keep_var[F.t[off]] = False
        use[F.minus[off]] = False
        use[F.plus[off]] = False
        act = np.flatnonzero(use)
        cols = np.flatnonzero(keep_var)
        rhs_b = np.where(upper[act], u[act], l[act])
        sol = kkt.solve(act, cols, np.concatenate([-q[cols], rhs_b]))
        if sol is None:
            return None
        v_new = np.zeros(n)
        v_new[cols] = sol[: len(cols)]
        y_new = np.zeros(m)
        y_new[act] = sol[len(cols) :]
        v_new[F.t[off]] = np.abs(v_new[F.z[off]] - F.e[off])
        Av_new = A @ v_new
        over = (Av_new - u > feas_tol) & ~use
        under = (l - Av_new > feas_tol) & ~use
        ytol = 1e-12 * (1.0 + float(np.abs(y_new).max(initial=0)))
        wrong = use & ~eq & ((upper & (y_new < -ytol)) | (lower & (y_new > ytol)))
        if not over.any() and not under.any() and not wrong.any():
            return v_new, y_new, ActiveSet(upper & use, lower & use, keep_var)
        offenders = int(over.sum() + under.sum() + wrong.sum())
        if offenders < best:
            best, stale = offenders, 0
        else:
            stale += 1
            if patience is not None and stale >= patience:
                return None
            if stale >= 4:  # no progress: one change per round, and soon give up
                if careful and stale >= 12:
                    return None
                careful = True
        if careful:
            over, under, wrong = _worst(over, under, wrong, Av_new - u, l - Av_new, y_new)
        upper = (upper & ~wrong) | over
        lower = (lower & ~wrong) | under
        if F.nb:
            hit = over[F.sums][F.seg]
            if hit.any():
                F.t_rows_from_gap(v_new, upper, lower, np.flatnonzero(hit))
        v = v_new
    return None


def _worst(
    over: np.ndarray,
    under: np.ndarray,
    wrong: np.ndarray,
    above: np.ndarray,
    below: np.ndarray,
    y: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keep only the single worst change: the wrong-signed multiplier largest in size, or
    else the most violated bound."""
    keep = [np.zeros_like(over), np.zeros_like(under), np.zeros_like(wrong)]
    if wrong.any():
        i = int(np.argmax(np.where(wrong, np.abs(y), -1.0)))
        keep[2][i] = True
    else:
        viol = np.where(over, above, -np.inf)
        viol2 = np.where(under, below, -np.inf)
        if viol.max(initial=-np.inf) >= viol2.max(initial=-np.inf):
            keep[0][int(np.argmax(viol))] = True
        else:
            keep[1][int(np.argmax(viol2))] = True
    return keep[0], keep[1], keep[2]
