"""A structured interior-point start for QPs whose constraint rows each touch one node.

The elastic Hessian is 2H on every dimension (H banded), and every row of the method (a
bound, a segment half-space, a facet of an L1 ball) touches one node, so each Newton
system P + G'DG is banded and positive definite in node-major order and costs O(N). L1
balls enter as their 2^k facets (k <= MAX_FACET_DIMS); coordinates pinned by equality
rows are held fixed. The iteration (Mehrotra predictor-corrector) runs in the compiled
extension `_ipm_kernel`, built with the package; without it (`available()` false) the
cold start is PIQP's. The answer is only a start: the caller polishes it exactly and
checks its KKT conditions.
"""

from __future__ import annotations

import itertools
from types import ModuleType

import numpy as np
import scipy.sparse as sp

from .blocks import FlatBlocks
from .layout import NodeLayout

MAX_FACET_DIMS = 4
MAX_ITER = 60
BIG = 1e29

try:  # the extension, imported from this package only (never from a path at run time)
    from . import _ipm_kernel as _kernel
except ImportError:  # pragma: no cover - a build without a C compiler
    _kernel = None


def kernel() -> ModuleType | None:
    """The compiled kernel module (imported from this package's directory), or None."""
    return _kernel


def available() -> bool:
    """Whether the compiled kernel is installed."""
    return _kernel is not None


class StructuredIPM:
    """The constraint rows of one QP as node-local inequalities G z <= h, built once.
    Raises ValueError for a QP without this structure (the caller then uses PIQP)."""

    def __init__(self, layout: NodeLayout, A: sp.csr_matrix, flat: FlatBlocks, q: np.ndarray):
        N, d = layout.n_nodes, layout.dim
        self.N, self.d = N, d
        self.nz = N * d
        self.q = np.ascontiguousarray(q[: self.nz].reshape(d, N).T).reshape(-1)  # node-major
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
        # facets: sigma'(z - e) <= b for every sign vector sigma, balls grouped by size
        f_node, f_coef, f_off, f_blk = [], [], [], []
        for k in np.unique(sizes):
            which = np.flatnonzero(sizes == k)
            entries = sizes[flat.seg] == k  # each ball's entries contiguous, balls in order
            zc = flat.z[entries].reshape(len(which), int(k))  # (nb, k)
            e = flat.e[entries].reshape(len(which), int(k))
            signs = np.array(list(itertools.product((1.0, -1.0), repeat=int(k))))  # (F, k)
            nb, F = len(which), len(signs)
            dims = zc // N
            if int(k) == d and np.array_equal(dims, np.broadcast_to(np.arange(d), dims.shape)):
                # balls over every dimension in order (the usual case): the facets are the
                # sign vectors themselves
                c = np.repeat(signs[None, :, :], nb, axis=0)
            else:
                c = np.zeros((nb, F, d))
                idx_b, idx_f = np.arange(nb)[:, None, None], np.arange(F)[None, :, None]
                c[idx_b, idx_f, dims[:, None, :]] = signs[None, :, :]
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
        fixed: dict[int, float] = {}
        for r in np.flatnonzero(eq):
            c = int(self.p_col[r])
            a = float(self.p_coef[r].sum())
            fixed.setdefault(c, pu[r] / a)
        up = ~eq & (pu < BIG)
        lo = ~eq & (pl > -BIG)
        b_blk = u[self.flat.sums]
        fk = b_blk[self.f_blk] < BIG  # facets of balls with a finite radius
        node = np.concatenate([self.p_node[up], self.p_node[lo], self.f_node[fk]])
        coef = np.concatenate([self.p_coef[up], -self.p_coef[lo], self.f_coef[fk]])
        h = np.concatenate([pu[up], -pl[lo], (self.f_off + b_blk[self.f_blk])[fk]])
        return node, coef, h, fixed, up, lo, eq, fk

    def solve(
        self, l: np.ndarray, u: np.ndarray, z0: np.ndarray, tol: float = 1e-8
    ) -> tuple[np.ndarray, np.ndarray, int] | None:
        """(v, y, iterations) near the QP's optimum (y in the QP's sign convention), or None
        (no kernel, an equality over several coordinates, no convergence)."""
        if _kernel is None:
            return None
        N, d, n = self.N, self.d, self.nz
        try:
            node, coef, h, fixed, up, lo, eq, fk = self._rows(l, u)
        except ValueError:
            return None
        R = len(h)
        Z = np.ascontiguousarray(z0[:n].reshape(d, N).T).reshape(-1)  # node-major
        fmask = np.zeros(n, dtype=np.uint8)  # node-major flat index i * d + dd
        if fixed:
            cols = np.fromiter(fixed.keys(), dtype=np.int64)
            flat = (cols % N) * d + cols // N
            fmask[flat] = 1
            Z[flat] = np.fromiter(fixed.values(), dtype=float)
        scale_h = 1.0 + float(np.abs(h).max(initial=0))
        scale_q = 1.0 + float(np.abs(self.q).max(initial=0))
        # a strictly interior, centred first iterate
        s = h - np.einsum("ra,ra->r", coef, Z.reshape(N, d)[node])
        w = np.ones(R)
        s = s + max(-1.5 * float(s.min(initial=1.0)), 0.0)
        s = np.maximum(s, 1e-8 * scale_h)
        sw = float(s @ w)
        s = s + 0.5 * sw / max(float(w.sum()), 1e-300)
        w = w + 0.5 * sw / max(float(s.sum()), 1e-300)
        status = _kernel.iterate(
            N, d, self.k, np.ascontiguousarray(self.ab_P), self.q,
            np.ascontiguousarray(node, dtype=np.int64), np.ascontiguousarray(coef),
            np.ascontiguousarray(h), fmask, Z, s, w, tol, scale_h, scale_q, MAX_ITER,
        )  # fmt: skip
        if status < 0:
            return None
        v, y = self._to_structure(Z.reshape(N, d), w, up, lo, eq, fk)
        return v, y, int(status)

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
        F = self.flat
        nb = F.nb
        lam = np.bincount(self.f_blk, weights=wf, minlength=nb)
        mu_t = np.zeros(len(F.t))
        if nb:
            # per auxiliary variable: sum over its ball's facets of w * sigma on its dim
            per = np.zeros((nb, d))
            for dd in range(d):
                per[:, dd] = np.bincount(self.f_blk, weights=wf * self.f_coef[:, dd], minlength=nb)
            mu_t = per[F.seg, F.z // N]
        y[F.sums] = lam
        y[F.minus] = 0.5 * (mu_t + lam[F.seg])
        y[F.plus] = 0.5 * (mu_t - lam[F.seg])
        v[F.t] = np.abs(v[F.z] - F.e)
        # equality rows: their multiplier closes stationarity on the pinned coordinate
        if eq.any():
            grad = (2.0 * (self.H @ Z) + self.q.reshape(N, d)).T.reshape(-1)
            grad += (A.T @ y)[: self.nz]
            seen: set[int] = set()
            for r in self.plain[eq]:
                c = int(self.first_col[r])
                if c not in seen:
                    seen.add(c)
                    y[r] = -grad[c] / float(self.first_val[r])
        return v, y
