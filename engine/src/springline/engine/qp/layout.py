"""The elastic structure behind a QP: z = x - anchors, P_zz = 2H on every dimension.

The range-space solves of the eliminated KKT systems (compact.py) and the unconstrained
optimum go through one banded Cholesky of H, shared by every structure of a problem; the
interior-point start (ipm.py) builds on P's band.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack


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
