"""Reduced KKT systems with the L1 balls' auxiliary variables eliminated exactly.

In an active set, every dimension of an active L1 ball has a sign row fixing its t_d:
t_d = z_d - e_d (minus row), t_d = e_d - z_d (plus row), or both rows when z_d = e_d. So
the ball's sum row becomes one linear row s'(z - e) = b (s_d = +-1) plus an equality
z_d = e_d for each dimension at zero gap, and its t variables, sign rows and their
multipliers follow by substitution. What is left is [[P, C'], [C, 0]] over the positions
and about one row per active ball: a third of the band of the full system, so a banded LU
several times cheaper. Any other shape of active set is left to the general path.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from .banded import BandedFactor, BandedKKT, refined

MINUS, PLUS, SUM = 1, 2, 3
RANGE_MAX = 24  # up to this many rows, solve through H's Cholesky instead of a banded LU


class RangeSpace:
    """[[P, C'], [C, 0]] through P's own factor (P = 2H per dimension, H banded definite):
    y = (C P^-1 C')^-1 (C P^-1 r - c), z = P^-1 (r - C'y). For few rows C it costs a few
    banded solves with H and one tiny dense Cholesky, where a factorization of the whole system
    costs O(N) Python-side work per active set."""

    def __init__(self, layout, cr: np.ndarray, cc: np.ndarray, cv: np.ndarray, mc: int) -> None:
        N, d = layout.n_nodes, layout.dim
        self.layout, self.N, self.d, self.mc = layout, N, d, mc
        node, dim = cc % N, cc // N
        Ct = np.zeros((N, d, mc))  # C' node-major: entry (node, dim, row); entries unique
        Ct[node, dim, cr] = cv
        self.Ct = Ct.reshape(N * d, mc)
        # P^-1 C' from H^-1's columns at the nodes the rows touch (P^-1 = H^-1 / 2 on each
        # dimension): as many banded solves as nodes, not rows times dimensions
        seen = np.zeros(N, dtype=bool)
        seen[node] = True
        nodes = np.flatnonzero(seen)
        which = (np.cumsum(seen) - 1)[node]
        E = np.zeros((N, len(nodes)))
        E[nodes, np.arange(len(nodes))] = 1.0
        S = np.zeros((len(nodes), d * mc))
        S[which, dim * mc + cr] = cv
        self.X = (layout.solve_P(E) @ S).reshape(N * d, mc)  # P^-1 C', node-major
        self.ok = True
        self.inv: np.ndarray | None = None
        self.S: np.ndarray | None = None
        self._w: tuple[bytes, np.ndarray] | None = None
        if not mc:
            return
        # C P^-1 C' is positive definite when C has full row rank: its Cholesky factor
        # judges that (pivots), and its explicit inverse (at most RANGE_MAX rows) makes
        # every later solve one small product (the caller refines against the full system)
        self.S = self.Ct.T @ self.X
        L, info = lapack.dpotrf(self.S, lower=1, clean=1)
        if info != 0:
            self.ok = False
            return
        piv = L.diagonal() ** 2
        self.ok = bool(piv.min() > 1e-13 * max(piv.max(), 1e-300))
        if self.ok:
            Linv, info = lapack.dtrtri(L, lower=1)
            self.ok = info == 0
            self.inv = Linv.T @ Linv

    def solve(self, rhs: np.ndarray) -> np.ndarray | None:
        """[z (dimension-major); y] for the right-hand side [r (dimension-major); c]."""
        if not self.ok:
            return None
        N, d, mc = self.N, self.d, self.mc
        nz = N * d
        r = rhs[:nz].reshape(d, N).T  # node-major (N, d)
        w = self.layout.solve_P(np.ascontiguousarray(r)).reshape(nz)
        if mc:
            assert self.inv is not None
            y = self.inv @ (self.Ct.T @ w - rhs[nz:])
            z = w - self.X @ y
        else:
            y = np.zeros(0)
            z = w
        out = np.concatenate([z.reshape(N, d).T.reshape(nz), y])
        return out if np.all(np.isfinite(out)) else None

    def solve_without(self, rhs: np.ndarray, keep: np.ndarray) -> np.ndarray | None:
        """As `solve`, for the system without the rows where `keep` is false (their
        multipliers returned as 0): C P^-1 C' loses those rows and columns, P^-1 C' those
        columns, so no new factorization is needed."""
        if not self.ok or self.S is None:
            return None
        N, d, nz = self.N, self.d, self.N * self.d
        key = rhs[:nz].tobytes()
        if self._w is None or self._w[0] != key:  # P^-1 r: the same for every deletion
            r = np.ascontiguousarray(rhs[:nz].reshape(d, N).T)
            self._w = (key, self.layout.solve_P(r).reshape(nz))
        w = self._w[1]
        y = np.zeros(self.mc)
        if keep.any():
            S = self.S[np.ix_(keep, keep)]
            L, info = lapack.dpotrf(S, lower=1, clean=1)
            if info != 0:
                return None
            y[keep], info = lapack.dpotrs(L, self.Ct[:, keep].T @ w - rhs[nz:][keep], lower=1)
            if info != 0:
                return None
        z = w - self.X @ y
        out = np.concatenate([z.reshape(N, d).T.reshape(nz), y])
        return out if np.all(np.isfinite(out)) else None


class CompactKKT:
    """Row and column roles of one QP's KKT matrix, for the eliminated factorization."""

    def __init__(
        self, node: np.ndarray, P: sp.csr_matrix, A: sp.csr_matrix, flat, nz: int, layout=None
    ) -> None:
        self.layout = layout  # NodeLayout: P = 2H on every dimension (range-space solves)
        self.P, self.A, self.At = P, A, A.T  # (A' as a CSC view: no conversion)
        self.nz = nz
        self.m, self.nvar = A.shape
        nvar = self.nvar
        p_row = np.repeat(np.arange(nvar), np.diff(P.indptr))
        a_row = np.repeat(np.arange(self.m), np.diff(A.indptr))
        # a bound on the norm of any reduced system, for the refinement's tolerances: the
        # largest absolute row sum of the full KKT matrix [[P, A'], [A, 0]], summed over its
        # coordinate entries (P's, then A's, then A''s)
        absa = np.abs(A.data)
        self.norm = float(
            np.bincount(
                np.concatenate([p_row, nvar + a_row, A.indices]),
                weights=np.concatenate([np.abs(P.data), absa, absa]),
                minlength=nvar + self.m,
            ).max(initial=0.0)
        )
        self.flat = flat
        self.node = node  # node of every item (variables, then rows)
        p_col = P.indices.astype(np.int64)
        zz = (p_row < nz) & (p_col < nz)
        self.pz = (p_row[zz], p_col[zz], P.data[zz])
        # the elimination needs P to act on positions only, and rows other than the balls'
        # to touch positions only
        self.ok = not np.any((p_row >= nz) | (p_col >= nz))
        self.kind = np.zeros(self.m, dtype=np.int64)
        self.row_flat = np.full(self.m, -1, dtype=np.int64)
        self.row_blk = np.full(self.m, -1, dtype=np.int64)
        F = flat
        self.kind[F.minus] = MINUS
        self.kind[F.plus] = PLUS
        self.kind[F.sums] = SUM
        self.row_flat[F.minus] = np.arange(len(F.z))
        self.row_flat[F.plus] = np.arange(len(F.z))
        self.row_blk[F.sums] = np.arange(F.nb)
        self.t_flat = np.full(nvar, -1, dtype=np.int64)
        self.t_flat[F.t] = np.arange(len(F.t))
        self.Az = A  # plain rows touch positions only (checked below)
        if self.m and np.any((A.indices >= nz) & (self.kind[a_row] == 0)):
            self.ok = False

    def factor(self, rows: np.ndarray, cols: np.ndarray) -> CompactFactor | None:
        """The eliminated factorization for this active set, or None when it does not apply."""
        nz, F = self.nz, self.flat
        if not self.ok or len(cols) < nz or cols[nz - 1] != nz - 1:
            return None
        fk = self.t_flat[cols[nz:]]
        if np.any(fk < 0):
            return None
        nf = len(F.z)
        kind = self.kind[rows]
        m_act = np.zeros(nf, dtype=bool)
        p_act = np.zeros(nf, dtype=bool)
        m_act[self.row_flat[rows[kind == MINUS]]] = True
        p_act[self.row_flat[rows[kind == PLUS]]] = True
        s_act = np.zeros(F.nb, dtype=bool)
        s_act[self.row_blk[rows[kind == SUM]]] = True
        kept = np.zeros(nf, dtype=bool)
        kept[fk] = True
        # the elimination needs the t of every ball whose sum row is active kept (a kept ball
        # may have left its sum row: a homotopy event), no sign row without its t, and at
        # most one t per ball without a sign row (then fixed by the ball's active sum row)
        if np.any(s_act[F.seg] & ~kept) or np.any(~kept & (m_act | p_act)):
            return None
        free = kept & ~m_act & ~p_act
        if free.any():
            fb = F.seg[free]
            if len(np.unique(fb)) != len(fb) or not np.all(s_act[fb]):
                return None
        return CompactFactor(self, rows, cols, kind, fk, kept, m_act, p_act, s_act)


class CompactFactor:
    """One eliminated factorization; `solve` maps a right-hand side of the full reduced
    system in and its solution out, refined against the full system."""

    def __init__(
        self,
        ck: CompactKKT,
        rows: np.ndarray,
        cols: np.ndarray,
        kind: np.ndarray,
        fk: np.ndarray,
        kept: np.ndarray,
        m_act: np.ndarray,
        p_act: np.ndarray,
        s_act: np.ndarray,
    ) -> None:
        F, nz = ck.flat, ck.nz
        self.ck, self.rows, self.cols, self.kind, self.fk = ck, rows, cols, kind, fk
        self.M = kept & m_act & ~p_act
        self.Pp = kept & p_act & ~m_act
        self.B = kept & m_act & p_act
        self.free = kept & ~m_act & ~p_act
        self.sign = np.where(self.M, 1.0, np.where(self.Pp, -1.0, 0.0))
        self.s_act = s_act
        self.free_blk = np.zeros(F.nb, dtype=bool)
        self.free_blk[F.seg[self.free]] = True
        self.free_flat = np.flatnonzero(self.free)
        plain_pos = np.flatnonzero(kind == 0)
        plain_rows = rows[plain_pos]
        blocks = np.flatnonzero(s_act & ~self.free_blk)
        bflat = np.flatnonzero(self.B)
        n_p, n_s, n_b = len(plain_rows), len(blocks), len(bflat)
        mc = n_p + n_s + n_b
        self.plain_pos, self.blocks, self.bflat = plain_pos, blocks, bflat
        self.n_p, self.n_s = n_p, n_s
        # C: plain rows as they are, one row per active ball, one per zero-gap dimension
        Az = ck.Az
        starts, ends = Az.indptr[plain_rows], Az.indptr[plain_rows + 1]
        counts = ends - starts
        # the entries of those rows: starts[r] + 0 .. counts[r] - 1, without a Python loop
        first = np.cumsum(counts) - counts
        take = np.repeat(starts - first, counts) + np.arange(int(counts.sum()))
        c_row = [np.repeat(np.arange(n_p), counts)]
        c_col = [Az.indices[take].astype(np.int64)]
        c_val = [Az.data[take]]
        blk_row = np.full(F.nb, -1, dtype=np.int64)
        blk_row[blocks] = n_p + np.arange(n_s)
        # sign rows of balls with a row of their own (a kept ball that left its sum row has
        # none: its multiplier is zero, its t's follow from their sign rows alone)
        sf = np.flatnonzero((self.M | self.Pp) & (blk_row[F.seg] >= 0))
        c_row.append(blk_row[F.seg[sf]])
        c_col.append(F.z[sf])
        c_val.append(self.sign[sf])
        c_row.append(n_p + n_s + np.arange(n_b))
        c_col.append(F.z[bflat])
        c_val.append(np.ones(n_b))
        cr, cc, cv = np.concatenate(c_row), np.concatenate(c_col), np.concatenate(c_val)
        self.lu: BandedFactor | RangeSpace | None
        if mc <= RANGE_MAX and ck.layout is not None and ck.layout.chol is not None:
            self.lu = RangeSpace(ck.layout, cr, cc, cv, mc)
        else:
            pi, pj, pv = ck.pz
            i = np.concatenate([pi, nz + cr, cc])
            j = np.concatenate([pj, cc, nz + cr])
            v = np.concatenate([pv, cv, cv])
            row_node = np.concatenate(
                [
                    ck.node[ck.nvar + plain_rows],
                    ck.node[F.z[F.seg.searchsorted(blocks)]] if n_s else np.zeros(0, np.int64),
                    ck.node[F.z[bflat]],
                ]
            ).astype(np.int64)
            band = BandedKKT(i, j, v, np.concatenate([ck.node[:nz], row_node]))
            self.lu = band.factor(np.arange(nz + mc), refine=False)
        self.blk_row = blk_row
        self._reduced: tuple[bytes, tuple] | None = None  # the last `relaxed` reduction
        self.size = len(cols) + len(rows)
        self.norm = ck.norm

    def _once(self, rhs: np.ndarray) -> np.ndarray | None:
        rhs_c, parts = self._reduce(rhs)
        assert self.lu is not None
        xc = self.lu.solve(rhs_c)
        return None if xc is None else self._expand(xc, parts)

    def _reduce(self, rhs: np.ndarray) -> tuple[np.ndarray, tuple]:
        """The compact right-hand side of a full one, and the pieces `_expand` needs."""
        ck, F, nz = self.ck, self.ck.flat, self.ck.nz
        nf = len(F.z)
        ncols = len(self.cols)
        rz = rhs[:nz].copy()
        rt = np.zeros(nf)
        rt[self.fk] = rhs[nz:ncols]
        rr = rhs[ncols:]
        kind = self.kind
        rm = np.zeros(nf)
        rp = np.zeros(nf)
        rs = np.zeros(F.nb)
        rm[ck.row_flat[self.rows[kind == MINUS]]] = rr[kind == MINUS]
        rp[ck.row_flat[self.rows[kind == PLUS]]] = rr[kind == PLUS]
        rs[ck.row_blk[self.rows[kind == SUM]]] = rr[kind == SUM]
        sign = self.sign
        # a ball with a free t has its multiplier fixed by that t's own equation
        ys_known = np.zeros(F.nb)
        ys_known[F.seg[self.free_flat]] = rt[self.free_flat]
        np.add.at(rz, F.z, sign * (rt - ys_known[F.seg]))
        tB = 0.5 * (rp - rm)
        contrib = np.where(self.M, rm, 0.0) - np.where(self.Pp, rp, 0.0) - np.where(self.B, tB, 0.0)
        rhs_s = rs + np.bincount(F.seg, weights=contrib, minlength=F.nb)
        rhs_c = np.concatenate(
            [rz, rr[self.plain_pos], rhs_s[self.blocks], 0.5 * (rm + rp)[self.bflat]]
        )
        return rhs_c, (rt, rm, rp, rs, tB, ys_known)

    def _expand(self, xc: np.ndarray, parts: tuple) -> np.ndarray:
        """The full reduced system's solution from the compact one."""
        ck, F, nz = self.ck, self.ck.flat, self.ck.nz
        rt, rm, rp, rs, tB, ys_known = parts
        nf = len(F.z)
        ncols = len(self.cols)
        kind = self.kind
        z = xc[:nz]
        yc = xc[nz:]
        ys = ys_known.copy()
        ys[self.blocks] = yc[self.n_p : self.n_p + self.n_s]
        mu = np.zeros(nf)
        mu[self.bflat] = yc[self.n_p + self.n_s :]
        ysf = ys[F.seg]
        zf = z[F.z]
        t = np.where(self.M, zf - rm, np.where(self.Pp, rp - zf, np.where(self.B, tB, 0.0)))
        if len(self.free_flat):  # the free t closes its ball's sum row
            fs = F.seg[self.free_flat]
            others = np.bincount(F.seg, weights=t, minlength=F.nb)
            t[self.free_flat] = rs[fs] - others[fs]
        ym = np.where(self.M, ysf - rt, np.where(self.B, 0.5 * (mu - rt + ysf), 0.0))
        yp = np.where(self.Pp, rt - ysf, np.where(self.B, 0.5 * (mu + rt - ysf), 0.0))
        out = np.empty(self.size)
        out[:nz] = z
        out[nz:ncols] = t[self.fk]
        yr = np.empty(len(self.rows))
        yr[self.plain_pos] = yc[: self.n_p]
        sel = kind == MINUS
        yr[sel] = ym[ck.row_flat[self.rows[sel]]]
        sel = kind == PLUS
        yr[sel] = yp[ck.row_flat[self.rows[sel]]]
        sel = kind == SUM
        yr[sel] = ys[ck.row_blk[self.rows[sel]]]
        out[ncols:] = yr
        return out

    def relaxed(self, rhs: np.ndarray, drop: np.ndarray) -> np.ndarray | None:
        """The solution of this system without the rows where `drop` is true (positions in
        `rows`), from this factorization: the compact rows they make are deleted from the
        range-space system, nothing is factored again. The dropped rows are plain rows or
        balls' sum rows (a ball's sign rows go with it; its t's come back meaningless and
        every dropped row's multiplier as 0); None for any other shape, or when the factor
        is not a range space."""
        if not isinstance(self.lu, RangeSpace):
            return None
        ck, F = self.ck, self.ck.flat
        kind = self.kind
        sign_row = (kind == MINUS) | (kind == PLUS)
        balls = ck.row_blk[self.rows[drop & (kind == SUM)]]
        dropped = np.zeros(F.nb, dtype=bool)
        dropped[balls] = True
        in_ball = dropped[F.seg]
        signs = np.flatnonzero(sign_row)
        sign_ball = F.seg[ck.row_flat[self.rows[signs]]]  # the ball of each sign row
        if np.any(drop[signs] & ~dropped[sign_ball]):
            return None  # a sign row without its ball
        if balls.size:
            # a freed ball's sign rows go with it (t is then free above: they cannot bind)
            drop = drop.copy()
            drop[signs[dropped[sign_ball]]] = True
            if self.free_blk[balls].any():
                return None
        keep = np.ones(self.lu.mc, dtype=bool)
        keep[: self.n_p] = ~drop[self.plain_pos]
        if balls.size:
            pos = np.searchsorted(self.blocks, balls)
            if np.any(pos >= len(self.blocks)) or not np.array_equal(self.blocks[pos], balls):
                return None
            keep[self.n_p + pos] = False
            keep[self.n_p + self.n_s :] = ~in_ball[self.bflat]
        ncols = len(self.cols)
        if balls.size and np.any(rhs[ck.nz : ncols][in_ball[self.fk]] != 0.0):
            return None  # a dropped ball's t with a cost of its own: not this case
        # the dropped rows' entries of rhs reach only dropped compact rows and the dropped
        # balls' t (meaningless here), so one reduction serves every deletion from `rhs`
        key = rhs.tobytes()
        if self._reduced is None or self._reduced[0] != key:
            self._reduced = (key, self._reduce(rhs))
        rhs_c, parts = self._reduced[1]
        xc = self.lu.solve_without(rhs_c, keep)
        return None if xc is None else self._expand(xc, parts)

    def _residual(self, x: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """rhs - K x for the full reduced system, through the QP's own P and A."""
        ck, ncols = self.ck, len(self.cols)
        v = np.zeros(ck.nvar)
        v[self.cols] = x[:ncols]
        y = np.zeros(ck.m)
        y[self.rows] = x[ncols:]
        top = ck.P @ v + ck.At @ y
        bottom = ck.A @ v
        return rhs - np.concatenate([top[self.cols], bottom[self.rows]])

    def solve(self, rhs: np.ndarray) -> np.ndarray | None:
        """x with K x = rhs over the reduced system (None: singular)."""
        if self.lu is None:
            return None
        x = self._once(rhs)
        if x is None:
            return None
        return refined(x, rhs, self._once, lambda z: self._residual(z, rhs), self.norm, 4)
