"""The demonstration-derived half of a compiled problem, shared between problems.

Everything here follows from the demonstrations and the elastic parameters alone: H, its
Cholesky and Newton band (NodeLayout), P and q of the QP, the unconstrained optimum.
Reproducing one skill under new constraints (a moved goal, a sweep, a family, a stored
skill reproduced again) needs none of it rebuilt, so each process keeps the last few in a
small LRU keyed by a hash of that content; constraints and obstacles are never part of it.
"""

from __future__ import annotations

import contextlib
import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from springline.schemas import Problem

from .assembly import Demos, Elastic, elastic, time_association
from .qp import NodeLayout

CACHE_ENTRIES = 16
CACHE_MAX_VARIABLES = 6000  # nodes x dimensions: larger objectives are cheap to rebuild
# relative to their solve, and would hold megabytes each


@dataclass
class Objective:
    """H, b (el); the layout holding H's factor; P_zz = 2H per dimension and q_z."""

    el: Elastic
    layout: NodeLayout
    P_z: sp.csc_matrix
    q_z: np.ndarray
    _P_by_size: dict[int, sp.csr_matrix] = field(default_factory=dict)
    _cold: np.ndarray | None = None

    def P(self, n_var: int) -> sp.csr_matrix:
        """P over (z, t) with n_var variables: 2H per dimension, zero on t (the last 32
        sizes kept). P_z is symmetric, so its CSC arrays are its CSR arrays too."""
        P = self._P_by_size.get(n_var)
        if P is None:
            Pz, nz = self.P_z, self.P_z.shape[0]
            indptr = np.concatenate([Pz.indptr, np.full(n_var - nz, Pz.nnz)])
            P = sp.csr_matrix((Pz.data, Pz.indices, indptr), shape=(n_var, n_var))
            if len(self._P_by_size) >= 32:
                with contextlib.suppress(RuntimeError, StopIteration, KeyError):  # threads
                    self._P_by_size.pop(next(iter(self._P_by_size)))
            self._P_by_size[n_var] = P
        return P

    def unconstrained(self) -> np.ndarray:
        """z minimising the objective alone (zeros when that is not unique), computed once."""
        if self._cold is None:
            cold = np.zeros(len(self.q_z))
            if self.layout.chol is not None:  # P = 2H on every dimension
                n, d = self.layout.n_nodes, self.layout.dim
                rhs = np.ascontiguousarray(-self.q_z.reshape(d, n).T)
                z = self.layout.solve_P(rhs).T.reshape(-1)
                if np.all(np.isfinite(z)):
                    cold = z
            self._cold = cold
        return self._cold


def build(problem: Problem, demos: Demos, el: Elastic) -> Objective:
    """Assemble the objective's solver pieces for an association already made."""
    d = problem.dim
    H = el.H  # symmetric: its CSC arrays are its CSR arrays too
    layout = NodeLayout(problem.n_nodes, d, sp.csr_matrix((H.data, H.indices, H.indptr), H.shape))
    P_z = repeat_block(sp.csc_matrix((2.0 * H.data, H.indices, H.indptr), H.shape), d)
    a = demos.anchors
    q_z = np.concatenate([2.0 * (el.H @ a[:, k] - el.b[:, k]) for k in range(d)])
    return Objective(el, layout, P_z, q_z)


_cache: OrderedDict[bytes, Objective] = OrderedDict()
_lock = threading.Lock()


def _key(problem: Problem, demos: Demos) -> bytes:
    h = hashlib.blake2b(digest_size=20)
    h.update(
        repr((problem.n_nodes, problem.dim, problem.stretch, problem.bend, demos.gamma)).encode()
    )
    for a in (demos.samples, demos.weights, demos.s):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        h.update(b"|")
    return h.digest()


def for_time_association(problem: Problem, demos: Demos) -> Objective:
    """The objective with samples associated to nodes by time, from the cache when the
    same demonstrations and parameters were compiled before in this process."""
    small = problem.n_nodes * problem.dim <= CACHE_MAX_VARIABLES
    key = _key(problem, demos) if small else b""
    if small:
        with _lock:
            hit = _cache.get(key)
            if hit is not None:
                _cache.move_to_end(key)
                return hit
    obj = build(problem, demos, elastic(problem, demos, time_association(demos, problem.n_nodes)))
    if small:
        with _lock:
            _cache[key] = obj
            while len(_cache) > CACHE_ENTRIES:
                _cache.popitem(last=False)
    return obj


def clear_cache() -> None:
    """Forget every cached objective (tests, memory checks)."""
    with _lock:
        _cache.clear()


def repeat_block(M: sp.csc_matrix, d: int) -> sp.csc_matrix:
    """blockdiag(M, ..., M) with d copies, straight from M's arrays (scipy's block_diag
    costs more than the solve for a small problem)."""
    if d == 1:
        return M
    n, nnz = M.shape[0], M.nnz
    data = np.tile(M.data, d)
    indices = np.concatenate([M.indices + k * n for k in range(d)])
    indptr = np.concatenate([M.indptr[:-1] + k * nnz for k in range(d)] + [[d * nnz]])
    return sp.csc_matrix((data, indices, indptr), shape=(d * n, d * n))
