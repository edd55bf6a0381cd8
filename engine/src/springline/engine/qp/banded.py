"""Banded LU of the method's KKT systems, ordered node by node.

Every constraint row of this method touches one node only (a point or obstacle constraint
on x_node, its auxiliary t variables, a segment half-space at one end), and the elastic
energy couples a node to its next two neighbours. Ordered node by node (the node's
variables, then its rows), any reduced KKT system [[P, A'], [A, 0]] is therefore banded
with a bandwidth set by the variables and rows per node, not by N: LAPACK's banded LU
(partial pivoting) factors it in O(N) where a general sparse LDL' spends most of its time
in ordering and Python-side slicing.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg import lapack

MAX_BAND_SHARE = 0.125  # banded only while the half-bandwidth is below this share of the size


class BandedKKT:
    """The full KKT matrix of one QP as coordinate triples with a node per variable and per
    row; `factor` cuts out and factors the reduced system of an active set."""

    def __init__(self, i: np.ndarray, j: np.ndarray, v: np.ndarray, item_node: np.ndarray) -> None:
        self.i = np.asarray(i, dtype=np.int64)  # entries of the symmetric matrix, both halves,
        self.j = np.asarray(j, dtype=np.int64)  # without duplicates
        self.v = np.asarray(v, dtype=float)
        self.node = np.asarray(item_node, dtype=np.int64)
        self.size = len(self.node)

    def factor(self, idx: np.ndarray, refine: bool = True) -> BandedFactor | None:
        """Factor the system over items `idx` (in that order), or None when its band is too
        wide to pay off. A singular system gives a factor whose solves return None."""
        n = len(idx)
        if n == 0:
            return None
        loc = np.full(self.size, -1, dtype=np.int64)
        loc[idx] = np.arange(n)
        order = np.argsort(self.node[idx], kind="stable")
        pos = np.empty(n, dtype=np.int64)
        pos[order] = np.arange(n)
        ki, kj = loc[self.i], loc[self.j]
        mask = (ki >= 0) & (kj >= 0)
        pi, pj, vv = pos[ki[mask]], pos[kj[mask]], self.v[mask]
        kl = int(np.max(np.abs(pi - pj), initial=0))
        if n > 32 and kl > MAX_BAND_SHARE * n:
            return None
        return BandedFactor(n, kl, pos, pi, pj, vv, refine)


class BandedFactor:
    """LU of one reduced system in banded storage, with iterative refinement against the
    exact matrix (unless the caller refines: `refine=False`); a solve returns None when the
    system is (numerically) singular."""

    def __init__(
        self,
        n: int,
        k: int,
        pos: np.ndarray,
        pi: np.ndarray,
        pj: np.ndarray,
        vv: np.ndarray,
        refine: bool = True,
    ) -> None:
        self.n, self.k, self.pos, self.refine = n, k, pos, refine
        ab = np.zeros((3 * k + 1, n))
        ab[2 * k + pi - pj, pj] = vv
        self.lu, self.piv, info = lapack.dgbtrf(ab, k, k, overwrite_ab=1)
        diag = np.abs(self.lu[2 * k])
        self.ok = info == 0 and diag.size > 0 and diag.min() > 1e-13 * diag.max()
        if refine:
            self.pi, self.pj, self.vv = pi, pj, vv
            self.norm = float(np.bincount(pi, weights=np.abs(vv), minlength=n).max(initial=0.0))

    def _matvec(self, x: np.ndarray) -> np.ndarray:
        return np.bincount(self.pi, weights=self.vv * x[self.pj], minlength=self.n)

    def _lu_solve(self, b: np.ndarray) -> np.ndarray:
        x, _ = lapack.dgbtrs(self.lu, self.k, self.k, b, self.piv)
        return x

    def solve(self, rhs: np.ndarray) -> np.ndarray | None:
        """x with K x = rhs (rhs and x in the order of the items given to `factor`)."""
        if not self.ok:
            return None
        b = np.empty(self.n)
        b[self.pos] = rhs
        x = self._lu_solve(b)
        if not self.refine:
            return x[self.pos] if np.all(np.isfinite(x)) else None
        x = refined(x, b, self._lu_solve, lambda z: b - self._matvec(z), self.norm, 6)
        if x is None:
            return None
        return x[self.pos]


def refined(
    x: np.ndarray,
    rhs: np.ndarray,
    once: Callable[[np.ndarray], np.ndarray | None],
    residual: Callable[[np.ndarray], np.ndarray],
    norm: float,
    steps: int,
) -> np.ndarray | None:
    """Iterative refinement of x for K x = rhs (`once` solves approximately, `residual(x)` is
    rhs - K x). Accepted when the residual is within 1e-11 of |rhs| + |K| |x|; otherwise the
    system is taken as (numerically) singular and None returned."""
    scale_b = float(np.abs(rhs).max(initial=0))
    r = residual(x)
    res = float(np.abs(r).max(initial=0))
    for _ in range(steps):
        if res <= 1e-14 * (scale_b + norm * float(np.abs(x).max(initial=0))):
            break
        dx = once(r)
        if dx is None:
            return None
        x_new = x + dx
        r_new = residual(x_new)
        res_new = float(np.abs(r_new).max(initial=0))
        if res_new >= res:  # refinement stalled: keep the better iterate
            break
        x, r, res = x_new, r_new, res_new
    scale = scale_b + norm * float(np.abs(x).max(initial=0))
    if not (res <= 1e-11 * max(scale, 1e-300)) or not np.all(np.isfinite(x)):
        return None
    return x
