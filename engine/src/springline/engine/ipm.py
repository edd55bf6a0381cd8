"""A structured interior-point start for QPs whose constraint rows each touch one node.

When a lazy round adds many obstacle constraints at once, the exact active-set polish
needs a start close to the answer. This Mehrotra predictor-corrector method gives one in
15-30 iterations whatever the number of constraints: the elastic Hessian is 2H on every
dimension (H banded), every row (bound, half-space, facet of an L1 ball) touches one
node, so each Newton system P + G'DG is banded and positive definite in node-major order
and costs O(N) (LAPACK pbtrf). L1 balls enter as their 2^k facets (k <= MAX_FACET_DIMS);
coordinates pinned by equality rows are held fixed. The answer is only a start: the
caller polishes it exactly and checks its KKT conditions.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from . import kernel
from .polish import FlatBlocks

MAX_FACET_DIMS = 4
MAX_ITER = 60
BIG = 1e29


class NodeLayout:
    """z = x - anchors in dimension-major order (index d * N + i); P_zz = 2H on each d.
    One per compiled problem, shared by all its structures (and its Cholesky of H)."""

    def __init__(self, n_nodes: int, dim: int, H: sp.spmatrix) -> None:
        self.n_nodes, self.dim = n_nodes, dim
        self.H = sp.csr_matrix(H)
        self._chol: np.ndarray | bool | None = None
        self._band_P: tuple[int, np.ndarray] | None = None

    @property
    def band_P(self) -> tuple[int, np.ndarray]:
        """(k, ab): P = 2H on every dimension in node-major order (index i * d + dim) as a
        lower band of half-width k (LAPACK storage), the interior point's Newton base."""
        if self._band_P is None:
            d, n = self.dim, self.n_nodes * self.dim
            coo = sp.tril(self.H).tocoo()
            hb = int(np.max(coo.row - coo.col, initial=0))
            k = max(d * hb, d - 1)
            ab = np.zeros((k + 1, n))
            for dd in range(d):
                ab[(coo.row - coo.col) * d, coo.col * d + dd] += 2.0 * coo.data
            self._band_P = (k, ab)
        return self._band_P

    @property
    def chol(self) -> np.ndarray | None:
        """Banded Cholesky factor of H (lower, LAPACK storage), or None if H is not definite."""
        if self._chol is None:
            H = self.H
            n = self.n_nodes
            nb = min(2, n - 1)
            ab = np.zeros((nb + 1, n))
            for off in range(nb + 1):
                ab[off, : n - off] = H.diagonal(-off)
            c, info = lapack.dpbtrf(ab, lower=1)
            self._chol = c if info == 0 else False
        return None if self._chol is False else self._chol  # type: ignore[return-value]

    def solve_P(self, r: np.ndarray) -> np.ndarray:
        """P^{-1} r for r of shape (N, k) holding any number of right-hand sides per node
        (P = 2H on every dimension, so one banded solve with H serves them all)."""
        x, _ = lapack.dpbtrs(self.chol, r, lower=1)
        return x / 2.0


class StructuredIPM:
    """The constraint rows of one QP as node-local inequalities G z <= h, built once."""

    def __init__(
        self,
        layout: NodeLayout,
        A: sp.csr_matrix,
        flat: FlatBlocks,
        q: np.ndarray,
    ) -> None:
        N, d = layout.n_nodes, layout.dim
        self.N, self.d = N, d
        self.nz = N * d
        self.q = q[: self.nz].reshape(d, N).T.copy()  # node-major (N, d)
        self.H = layout.H
        self.k, self.ab_P = layout.band_P  # shared by every structure of the problem
        self.A = A
        self.flat = flat
        in_block = np.zeros(A.shape[0], dtype=bool)
        in_block[flat.minus] = in_block[flat.plus] = True
        in_block[flat.sums] = True
        self.plain = np.flatnonzero(~in_block)
        sizes = np.bincount(flat.seg, minlength=flat.nb)
        if flat.nb and sizes.max() > MAX_FACET_DIMS:
            raise ValueError("an L1 ball with too many dimensions for facets")
        # plain rows: node and coefficients over the node's dims
        sub = A[self.plain] if len(self.plain) else sp.csr_matrix((0, A.shape[1]))
        if sub.nnz and int(sub.indices.max()) >= self.nz:
            raise ValueError("a plain row touches auxiliary variables")
        counts = np.diff(sub.indptr)
        if np.any(counts == 0):
            raise ValueError("an empty row")
        rows_of = np.repeat(np.arange(sub.shape[0]), counts)
        node_e = sub.indices % N
        dim_e = sub.indices // N
        first = sub.indptr[:-1]
        self.p_node = node_e[first] if len(first) else np.zeros(0, dtype=np.int64)
        if np.any(node_e != self.p_node[rows_of]):
            raise ValueError("a row touches several nodes")
        self.p_coef = np.zeros((sub.shape[0], d))
        np.add.at(self.p_coef, (rows_of, dim_e), sub.data)
        self.p_single = counts == 1
        self.p_col = np.where(self.p_single, sub.indices[first] if len(first) else 0, -1)
        # facets: sigma'(z - e) <= b for every sign vector sigma, blocks grouped by size
        f_node, f_coef, f_off, f_blk = [], [], [], []
        for k in np.unique(sizes):
            which = np.flatnonzero(sizes == k)
            entries = sizes[flat.seg] == k  # each ball's entries contiguous, balls in order
            zc = flat.z[entries].reshape(len(which), int(k))  # (nb, k)
            e = flat.e[entries].reshape(len(which), int(k))
            signs = np.array(list(itertools.product((1.0, -1.0), repeat=int(k))))  # (F, k)
            nb, F = len(which), len(signs)
            c = np.zeros((nb, F, d))
            dims = zc // N
            c[np.arange(nb)[:, None, None], np.arange(F)[None, :, None], dims[:, None, :]] = signs[
                None, :, :
            ]
            f_coef.append(c.reshape(nb * F, d))
            f_node.append(np.repeat(zc[:, 0] % N, F))
            f_off.append((e @ signs.T).reshape(-1))
            f_blk.append(np.repeat(which, F))
        self.f_node = np.concatenate(f_node) if f_node else np.zeros(0, dtype=np.int64)
        self.f_coef = np.concatenate(f_coef) if f_coef else np.zeros((0, d))
        self.f_off = np.concatenate(f_off) if f_off else np.zeros(0)
        self.f_blk = np.concatenate(f_blk) if f_blk else np.zeros(0, dtype=np.int64)
        first = np.minimum(A.indptr[:-1], max(A.nnz - 1, 0))
        self.first_col = A.indices[first]  # of plain rows: their (only, for bounds) z entry
        self.first_val = A.data[first]

    def _rows(self, l: np.ndarray, u: np.ndarray):
        """G (as node, coef), h, and the fixed coordinates, for these bounds."""
        pl, pu = l[self.plain], u[self.plain]
        eq = (pu - pl) <= 1e-14 * (1.0 + np.abs(pu))
        if np.any(eq & ~self.p_single):
            raise ValueError("an equality row over several coordinates")
        fixed_idx = {}
        for r in np.flatnonzero(eq):
            c = int(self.p_col[r])
            a = float(self.p_coef[r].sum())
            fixed_idx.setdefault(c, pu[r] / a)
        up = ~eq & (pu < BIG)
        lo = ~eq & (pl > -BIG)
        b_blk = u[self.flat.sums]
        fk = b_blk[self.f_blk] < BIG  # facets of balls with a finite radius
        node = np.concatenate([self.p_node[up], self.p_node[lo], self.f_node[fk]])
        coef = np.concatenate([self.p_coef[up], -self.p_coef[lo], self.f_coef[fk]])
        h = np.concatenate([pu[up], -pl[lo], (self.f_off + b_blk[self.f_blk])[fk]])
        return node, coef, h, fixed_idx, up, lo, eq, fk

    def solve(
        self, l: np.ndarray, u: np.ndarray, z0: np.ndarray, tol: float = 1e-8
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(v, y) of the QP near its optimum (y in OSQP's sign convention), or None."""
        N, d, n = self.N, self.d, self.nz
        try:
            node, coef, h, fixed, up, lo, eq, fk = self._rows(l, u)
        except ValueError:
            return None
        R = len(h)
        Z = z0[:n].reshape(d, N).T.copy()
        fmask = np.zeros(n, dtype=bool)  # node-major flat index i * d + dd
        if fixed:
            cols = np.fromiter(fixed.keys(), dtype=np.int64)
            flat = (cols % N) * d + cols // N
            fmask[flat] = True
            Zf = Z.reshape(-1)
            Zf[flat] = np.fromiter(fixed.values(), dtype=float)

        scale_h = 1.0 + float(np.abs(h).max(initial=0))
        scale_q = 1.0 + float(np.abs(self.q).max(initial=0))
        s = h - np.einsum("ra,ra->r", coef, Z[node])
        w = np.ones(R)
        s = s + max(-1.5 * float(s.min(initial=1.0)), 0.0)
        s = np.maximum(s, 1e-8 * scale_h)
        sw = float(s @ w)
        s = s + 0.5 * sw / max(float(w.sum()), 1e-300)
        w = w + 0.5 * sw / max(float(s.sum()), 1e-300)
        lib = kernel.load()
        if lib is not None:  # the same iteration, compiled
            Zf = np.ascontiguousarray(Z.reshape(-1))
            status = kernel.iterate(
                lib, self.ab_P, self.q.reshape(-1), node, coef, h, fmask, Zf, s, w,
                tol, scale_h, scale_q, MAX_ITER, N, d,
            )  # fmt: skip
            if status < 0:
                return None
            return self._to_structure(Zf.reshape(N, d), w, up, lo, eq, fk)

        cols_nm = (node[:, None] * d + np.arange(d)[None, :]).ravel()
        Gm = sp.csr_matrix((coef.ravel(), (np.repeat(np.arange(R), d), cols_nm)), shape=(R, n))
        Gm.eliminate_zeros()
        GmT = Gm.T.tocsr()

        def G(Zm: np.ndarray) -> np.ndarray:
            return Gm @ Zm.reshape(-1)

        def Gt(w: np.ndarray) -> np.ndarray:
            return (GmT @ w).reshape(N, d)

        # the banded Newton matrix (lower storage, node-major): P plus, per node, the d x d
        # block sum_r D_r g_r g_r' of its rows, scattered by precomputed flat indices
        pairs = [(a, b) for a in range(d) for b in range(a + 1)]
        cab = np.stack([coef[:, a] * coef[:, b] for a, b in pairs], axis=1)  # (R, pairs)
        target = np.stack([(a - b) * n + node * d + b for a, b in pairs], axis=1).ravel()
        size = (self.k + 1) * n
        # ab = ab_P + T D: T maps each row's D_r onto its entries g_r g_r' (one matvec)
        T = sp.csc_matrix(
            (cab.ravel(), (target, np.repeat(np.arange(R), len(pairs)))), shape=(size, R)
        )
        fixed_flat = np.flatnonzero(fmask)
        zero_at = np.concatenate(
            [off * n + fixed_flat for off in range(self.k + 1)]
            + [off * n + (fixed_flat - off)[fixed_flat >= off] for off in range(1, self.k + 1)]
        )
        ab_P = self.ab_P.ravel()
        for _ in range(MAX_ITER):
            rd = 2.0 * (self.H @ Z) + self.q + Gt(w)
            rd.reshape(-1)[fmask] = 0.0
            rp = G(Z) + s - h
            mu = float(s @ w) / max(R, 1)
            if (
                float(np.abs(rp).max(initial=0)) <= tol * scale_h
                and float(np.abs(rd).max(initial=0)) <= tol * scale_q
                and mu <= tol * tol * scale_h * scale_q
            ):
                break
            D = w / s
            ab = ab_P + T @ D
            ab[zero_at] = 0.0
            ab[fixed_flat] = 1.0
            c, info = lapack.dpbtrf(ab.reshape(self.k + 1, n), lower=1)
            if info != 0:
                return None
            newton = _Newton(c, rd, rp, w, s, fmask, G, Gt)
            _, dsa, dwa = newton.step(s * w)
            aa = min(_step(s, dsa), _step(w, dwa))
            mu_aff = float((s + aa * dsa) @ (w + aa * dwa)) / max(R, 1)
            sigma = (mu_aff / mu) ** 3 if mu > 0 else 0.0
            dZ, ds, dw = newton.step(s * w + dsa * dwa - sigma * mu)
            alpha = min(1.0, 0.995 * min(_step(s, ds), _step(w, dw)))
            Z = Z + alpha * dZ
            s = s + alpha * ds
            w = w + alpha * dw
            if not (np.all(np.isfinite(Z)) and np.all(np.isfinite(w))):
                return None
        else:
            return None
        return self._to_structure(Z, w, up, lo, eq, fk)

    def _to_structure(
        self,
        Z: np.ndarray,
        w: np.ndarray,
        up: np.ndarray,
        lo: np.ndarray,
        eq: np.ndarray,
        fk: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Map z and the multipliers of G z <= h back onto the QP's variables and rows."""
        N, d = self.N, self.d
        A = self.A
        m, nvar = A.shape
        v = np.zeros(nvar)
        v[: self.nz] = Z.T.reshape(-1)
        y = np.zeros(m)
        nu, nl = int(up.sum()), int(lo.sum())
        wu, wl = w[:nu], w[nu : nu + nl]
        wf = np.zeros(len(fk))  # facets of balls without a radius (freed) carry nothing
        wf[fk] = w[nu + nl :]
        y[self.plain[up]] += wu
        y[self.plain[lo]] -= wl
        nb = self.flat.nb
        lam = np.bincount(self.f_blk, weights=wf, minlength=nb)
        F = self.flat
        dims_t = F.z // N
        mu_t = np.zeros(len(F.t))
        if nb:
            # per auxiliary variable: sum over its block's facets of w * sigma on its dim
            per = np.zeros((nb, d))
            for dd in range(d):
                per[:, dd] = np.bincount(self.f_blk, weights=wf * self.f_coef[:, dd], minlength=nb)
            mu_t = per[F.seg, dims_t]
        y[F.sums] = lam
        y[F.minus] = 0.5 * (mu_t + lam[F.seg])
        y[F.plus] = 0.5 * (mu_t - lam[F.seg])
        v[F.t] = np.abs(v[F.z] - F.e)
        # equality rows: their multiplier closes stationarity on the pinned coordinate
        grad = (2.0 * (self.H @ Z) + self.q).T.reshape(-1) + (self.A.T @ y)[: self.nz]
        seen: set[int] = set()
        for r in self.plain[eq]:
            c = int(self.first_col[r])
            if c not in seen:
                seen.add(c)
                y[r] = -grad[c] / float(self.first_val[r])
        return v, y


@dataclass
class _Newton:
    """One factored Newton matrix with the residuals of its iterate."""

    c: np.ndarray
    rd: np.ndarray
    rp: np.ndarray
    w: np.ndarray
    s: np.ndarray
    fmask: np.ndarray
    G: Callable[[np.ndarray], np.ndarray]
    Gt: Callable[[np.ndarray], np.ndarray]

    def step(self, rc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(dz, ds, dw) for the complementarity target s w = s w - rc."""
        rhs = -self.rd - self.Gt((self.w * self.rp - rc) / self.s)
        flat = rhs.reshape(-1)
        flat[self.fmask] = 0.0
        x, _ = lapack.dpbtrs(self.c, flat, lower=1)
        dZ = x.reshape(self.rd.shape)
        ds = -self.rp - self.G(dZ)
        dw = (-rc - self.w * ds) / self.s
        return dZ, ds, dw


def _step(x: np.ndarray, dx: np.ndarray) -> float:
    """Largest step in [0, inf) keeping x + step dx >= 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(dx < 0, x / -dx, np.inf)
    return float(ratio.min(initial=np.inf))
