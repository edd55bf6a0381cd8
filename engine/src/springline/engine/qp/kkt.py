"""The full KKT matrix [[P, A'], [A, 0]] of one QP and the factorizations of its reduced
systems: eliminated (L1 balls' t substituted out) and banded in node order when the
structure allows, else banded, dense LU (small) or QDLDL with refinement."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import qdldl
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg import lapack

from .banded import BandedFactor, BandedKKT
from .blocks import FlatBlocks
from .compact import CompactFactor, CompactKKT


@dataclass(frozen=True)
class ActiveSet:
    """The active set of a polished answer: rows at their upper/lower bound, kept columns."""

    upper: np.ndarray
    lower: np.ndarray
    keep_var: np.ndarray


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
        self._node: np.ndarray | None = None  # node of every variable, then of every row
        if var_node is not None:
            first = np.minimum(self.A.indptr[:-1], max(self.A.nnz - 1, 0))
            var_node = np.asarray(var_node)
            row_node = var_node[self.A.indices[first]] if self.A.nnz else np.zeros(self.m)
            self._node = np.concatenate([var_node, row_node]).astype(np.int64)
        self._compact: CompactKKT | None = None
        if self._node is not None and flat is not None and nz:
            self._compact = CompactKKT(self._node, self.P, self.A, flat, nz, layout)
        self._dense: np.ndarray | None = None
        self._full: sp.csr_matrix | None = None
        self._factors: dict[bytes, _Factor | BandedFactor | CompactFactor | None] = {}

    def _banded(self) -> BandedKKT | None:
        """The full KKT matrix as node-ordered coordinates for the banded factorization,
        built on first use (the eliminated one, when it applies, needs none of it)."""
        if self._band is None and self._node is not None:
            p_row = np.repeat(np.arange(self.n), np.diff(self.P.indptr))
            a_row = np.repeat(np.arange(self.m), np.diff(self.A.indptr))
            n = self.n
            i = np.concatenate([p_row, n + a_row, self.A.indices])
            j = np.concatenate([self.P.indices, self.A.indices, n + a_row])
            v = np.concatenate([self.P.data, self.A.data, self.A.data])
            self._band = BandedKKT(i, j, v, self._node)
        return self._band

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
        band = self._banded()
        if band is not None:
            banded = band.factor(idx)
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
    """Dense LU with iterative refinement; refuses a singular matrix. LAPACK's getrf and
    getrs are called directly: scipy's lu_factor and lu_solve wrap the same calls in
    batching and dispatch that cost more than these small systems' factorizations."""

    def __init__(self, K: np.ndarray) -> None:
        self.K = K
        lu, piv, info = lapack.dgetrf(K)
        if info != 0:  # > 0: an exactly zero pivot; < 0: an illegal argument
            raise np.linalg.LinAlgError("singular KKT system")
        self.lu = (lu, piv)
        d = np.abs(np.diag(lu))
        if d.size and d.min() <= 1e-13 * d.max():
            raise np.linalg.LinAlgError("singular KKT system")
        self.norm = float(np.abs(K).sum(axis=1).max(initial=0.0))

    def solve(self, rhs: np.ndarray) -> np.ndarray | None:
        x = self._lu_solve(rhs)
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
            x = x + self._lu_solve(r)
        return x if np.all(np.isfinite(x)) else None

    def _lu_solve(self, b: np.ndarray) -> np.ndarray:
        x, info = lapack.dgetrs(self.lu[0], self.lu[1], b)
        if info != 0:
            raise ValueError(f"illegal argument {-info} to getrs")
        return x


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


def finite_max(l: np.ndarray, u: np.ndarray) -> float:
    """Largest magnitude among the finite bounds (1e30 stands for infinity)."""
    b = np.abs(np.concatenate([l, u]))
    return float(b[b < 1e29].max(initial=0.0))
