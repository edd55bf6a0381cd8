"""Exact active-set polishing: solve the KKT system of the guessed active set directly.

OSQP's own polishing regularises and fails on this method's degenerate problems (the
auxiliary variables of an inactive L1 ball are undetermined). Here those variables and
rows are removed from the reduced KKT system, the remaining active rows are solved
exactly, and the guess is corrected (wrong-sign multipliers released, violated rows
added) until the answer satisfies every KKT condition.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import qdldl
import scipy.linalg as sla
import scipy.sparse as sp

from .banded import BandedFactor, BandedKKT
from .compact import CompactFactor, CompactKKT


@dataclass(frozen=True)
class ActiveSet:
    """The active set of a polished answer: rows at their upper/lower bound, kept columns."""

    upper: np.ndarray
    lower: np.ndarray
    keep_var: np.ndarray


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


class FlatBlocks:
    """A list of L1 blocks flattened into arrays (one entry per auxiliary variable), so the
    polish judges and updates every ball at once instead of ball by ball."""

    def __init__(self, blocks: list[L1Block]) -> None:
        empty = np.zeros(0, dtype=np.int64)
        cat = (lambda xs: np.concatenate(xs).astype(np.int64)) if blocks else (lambda xs: empty)
        sizes = np.fromiter((len(b.z_cols) for b in blocks), dtype=np.int64, count=len(blocks))
        self._set(
            cat([b.z_cols for b in blocks]),
            cat([b.t_cols for b in blocks]),
            np.concatenate([b.e for b in blocks]).astype(float) if blocks else np.zeros(0),
            cat([b.minus_rows for b in blocks]),
            cat([b.plus_rows for b in blocks]),
            np.repeat(np.arange(len(blocks)), sizes),
            np.fromiter((b.sum_row for b in blocks), dtype=np.int64, count=len(blocks)),
        )

    @classmethod
    def from_arrays(
        cls,
        z: np.ndarray,
        t: np.ndarray,
        e: np.ndarray,
        minus: np.ndarray,
        plus: np.ndarray,
        seg: np.ndarray,
        sums: np.ndarray,
    ) -> FlatBlocks:
        """Straight from the flat arrays (entries of each ball contiguous, balls in order)."""
        self = cls.__new__(cls)
        self._set(z, t, e, minus, plus, seg, sums)
        return self

    def _set(self, z, t, e, minus, plus, seg, sums) -> None:
        self.z, self.t, self.e = z, t, e
        self.minus, self.plus, self.seg, self.sums = minus, plus, seg, sums
        self.nb = len(sums)
        self.tol = 1e-9 * (1.0 + np.abs(self.e))
        self.tol_ball = np.bincount(seg, weights=self.tol, minlength=self.nb)
        self.start = np.searchsorted(seg, np.arange(self.nb + 1))  # entries of ball i

    def block(self, i: int) -> L1Block:
        """Ball i as an L1Block (views of the flat arrays)."""
        f = slice(int(self.start[i]), int(self.start[i + 1]))
        return L1Block(
            self.z[f], self.t[f], self.minus[f], self.plus[f], int(self.sums[i]), self.e[f]
        )

    def t_rows_from_gap(
        self, v: np.ndarray, upper: np.ndarray, lower: np.ndarray, which: np.ndarray | None = None
    ) -> None:
        """Activity of the t rows from the sign of z - e (both when z = e), for the flat
        entries `which` (all by default)."""
        z, e, tol, mi, pl = self.z, self.e, self.tol, self.minus, self.plus
        if which is not None:
            z, e, tol, mi, pl = z[which], e[which], tol[which], mi[which], pl[which]
        gap = v[z] - e
        upper[mi] = gap >= -tol  # z - t <= e is tight when z >= e
        lower[mi] = False
        lower[pl] = gap <= tol  # z + t >= e is tight when z <= e
        upper[pl] = False


def projected_zero_gaps(F: FlatBlocks, v: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Flat entries that end at zero gap when each ball's point is projected onto its L1
    ball of radius b (Euclidean projection: gaps soft-thresholded at the level where they
    sum to b); none for a ball already inside. With the same Hessian on every dimension a
    ball's optimum lies on such a face, so its dimensions at zero gap are a good guess."""
    if not len(F.z):
        return np.zeros(0, dtype=bool)
    a = np.abs(v[F.z] - F.e)
    over = np.bincount(F.seg, weights=a, minlength=F.nb) > b + F.tol_ball
    order = np.lexsort((-a, F.seg))
    a_s, seg_s = a[order], F.seg[order]
    cs = np.cumsum(a_s)
    start = F.start[:-1]
    base = np.concatenate([[0.0], cs])[start]  # sum before each ball's first entry
    cs -= base[seg_s]
    k = np.arange(len(a_s)) - start[seg_s] + 1
    keep = a_s * k > cs - b[seg_s]  # a prefix of each ball's sorted entries
    rho = np.bincount(seg_s, weights=keep, minlength=F.nb).astype(np.int64)
    last = np.maximum(start + rho - 1, start)
    lam = (cs[last] - b) / np.maximum(rho, 1)
    zero = np.zeros(len(a), dtype=bool)
    zero[order] = over[seg_s] & (rho[seg_s] > 0) & (a_s <= lam[seg_s])
    return zero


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
) -> tuple[np.ndarray, np.ndarray, ActiveSet] | None:
    """Polished (v, y) and its active set from an approximate (v, y) (or from the active
    set `start`, known to be that of v), or None."""
    F = blocks if isinstance(blocks, FlatBlocks) else FlatBlocks(blocks)
    A = kkt.A
    m, n = A.shape
    scale = 1.0 + _finite_max(l, u)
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


class KKT:
    """The full KKT matrix [[P, A^T], [A, 0]] of one QP, built once. Reduced systems (an
    active set) are cut out of it by index and their factorizations cached, so a sweep
    whose active set does not change costs one back-substitution per sample."""

    DENSE_MAX = 60
    CACHE = 4

    def __init__(
        self,
        P: sp.spmatrix,
        A: sp.spmatrix,
        var_node: np.ndarray | None = None,
        flat: FlatBlocks | None = None,
        nz: int = 0,
        layout=None,
    ) -> None:
        self.P = P.tocsr()
        self.A = A.tocsr()
        self.m, self.n = A.shape
        self._band: BandedKKT | None = None
        if var_node is not None:
            p_row = np.repeat(np.arange(self.n), np.diff(self.P.indptr))
            a_row = np.repeat(np.arange(self.m), np.diff(self.A.indptr))
            n = self.n
            i = np.concatenate([p_row, n + a_row, self.A.indices])
            j = np.concatenate([self.P.indices, self.A.indices, n + a_row])
            v = np.concatenate([self.P.data, self.A.data, self.A.data])
            first = np.minimum(self.A.indptr[:-1], max(self.A.nnz - 1, 0))
            var_node = np.asarray(var_node)
            row_node = var_node[self.A.indices[first]] if self.A.nnz else np.zeros(self.m)
            self._band = BandedKKT(i, j, v, np.concatenate([var_node, row_node]))
        self._compact: CompactKKT | None = None
        if self._band is not None and flat is not None and nz:
            self._compact = CompactKKT(self._band, self.P, self.A, flat, nz, layout)
        self._dense: np.ndarray | None = None
        self._full: sp.csr_matrix | None = None
        self._factors: dict[bytes, _Factor | BandedFactor | CompactFactor | None] = {}

    def _general(self) -> None:
        """The dense or sparse KKT matrix for the general factorizations, built on demand."""
        if self._dense is not None or self._full is not None:
            return
        n = self.n
        if self.m + n <= self.DENSE_MAX:
            dense = np.zeros((n + self.m, n + self.m))
            dense[:n, :n] = self.P.toarray()
            a = self.A.toarray()
            dense[n:, :n] = a
            dense[:n, n:] = a.T
            self._dense = dense
        else:
            self._full = sp.bmat([[self.P, self.A.T], [self.A, None]], format="csr")

    def solve(self, rows: np.ndarray, cols: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
        """Solve [[P, A_rows^T], [A_rows, 0]] x = rhs over the kept columns (None: singular)."""
        key = rows.tobytes() + b"|" + cols.tobytes()
        if key not in self._factors:
            if len(self._factors) >= self.CACHE:
                self._factors.pop(next(iter(self._factors)))
            self._factors[key] = self._factor(rows, cols)
        f = self._factors[key]
        return None if f is None else f.solve(rhs)

    def cached(self, active: ActiveSet) -> _Factor | BandedFactor | CompactFactor | None:
        """The factorization made for `active` (a polished answer's set), if still cached."""
        rows = np.flatnonzero(active.upper | active.lower)
        cols = np.flatnonzero(active.keep_var)
        return self._factors.get(rows.tobytes() + b"|" + cols.tobytes())

    def _factor(
        self, rows: np.ndarray, cols: np.ndarray
    ) -> _Factor | BandedFactor | CompactFactor | None:
        if self._compact is not None:
            compact = self._compact.factor(rows, cols)
            if compact is not None and compact.lu is not None:
                return compact
        idx = np.concatenate([cols, self.n + rows])
        if self._band is not None:
            banded = self._band.factor(idx)
            if banded is not None:
                return banded
        self._general()
        try:
            if self._dense is not None:
                return _DenseFactor(self._dense[np.ix_(idx, idx)])
            assert self._full is not None
            return _LDLFactor(self._full[idx][:, idx].tocsc(), len(cols))
        except (RuntimeError, ValueError, np.linalg.LinAlgError, sla.LinAlgWarning):
            return None


class _Factor:
    def solve(self, rhs: np.ndarray) -> np.ndarray | None:  # pragma: no cover - interface
        raise NotImplementedError


class _DenseFactor(_Factor):
    """Dense LU with iterative refinement; refuses a singular matrix."""

    def __init__(self, K: np.ndarray) -> None:
        self.K = K
        with warnings.catch_warnings():
            warnings.simplefilter("error", sla.LinAlgWarning)
            self.lu = sla.lu_factor(K, check_finite=False)
        d = np.abs(np.diag(self.lu[0]))
        if d.size and d.min() <= 1e-13 * d.max():
            raise np.linalg.LinAlgError("singular KKT system")
        self.norm = float(np.abs(K).sum(axis=1).max(initial=0.0))

    def solve(self, rhs: np.ndarray) -> np.ndarray | None:
        x = sla.lu_solve(self.lu, rhs, check_finite=False)
        last = np.inf
        for _ in range(6):
            r = rhs - self.K @ x
            res = float(np.abs(r).max(initial=0))
            if (
                res
                <= 1e-15
                * (float(np.abs(rhs).max(initial=0)) + self.norm * float(np.abs(x).max(initial=0)))
                or res > 0.5 * last
            ):
                break
            last = res
            x = x + sla.lu_solve(self.lu, r, check_finite=False)
        return x if np.all(np.isfinite(x)) else None


class _LDLFactor(_Factor):
    """LDL' (QDLDL) of the quasi-definite [[P + dI, A'], [A, -dI]], which always factors,
    with iterative refinement against the exact K: no convergence means K is singular."""

    def __init__(self, K: sp.csc_matrix, n_primal: int) -> None:
        self.K = K
        m = K.shape[0]
        delta = 1e-10 * max(float(np.abs(K.diagonal()).max(initial=1.0)), 1.0)
        reg = np.concatenate([np.full(n_primal, delta), np.full(m - n_primal, -delta)])
        self.ldl = qdldl.Solver((K + sp.diags(reg)).tocsc())
        self.norm = float(abs(K).sum(axis=1).max())

    def solve(self, rhs: np.ndarray) -> np.ndarray | None:
        x = self.ldl.solve(rhs)
        last = np.inf
        for _ in range(12):
            r = rhs - self.K @ x
            res = float(np.abs(r).max(initial=0))
            scale = float(np.abs(rhs).max(initial=0)) + self.norm * float(np.abs(x).max(initial=0))
            if res <= 1e-15 * scale:
                break
            if res > 0.5 * last:  # stalled: keep the better iterate and judge it below
                break
            last = res
            x = x + self.ldl.solve(r)
        r = rhs - self.K @ x
        scale = float(np.abs(rhs).max(initial=0)) + self.norm * float(np.abs(x).max(initial=0))
        ok = float(np.abs(r).max(initial=0)) <= 1e-11 * max(scale, 1e-300)
        return x if ok and np.all(np.isfinite(x)) else None


def _finite_max(l: np.ndarray, u: np.ndarray) -> float:
    """Largest magnitude among the finite bounds (OSQP's 1e30 stands for infinity)."""
    b = np.abs(np.concatenate([l, u]))
    return float(b[b < 1e29].max(initial=0.0))
