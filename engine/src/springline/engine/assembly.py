"""Elastic-map objective: data association, node anchors and the block-banded Hessian.

The objective acts on each dimension separately with the same N x N matrix H, so the full
Hessian is block diagonal (one banded block per dimension) and is never formed densely.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from springline.schemas import Problem


@dataclass(frozen=True)
class Demos:
    """Demonstrations as arrays: samples (S, d), weights (S,), parameters s in [0, 1] (S,)."""

    samples: np.ndarray
    weights: np.ndarray
    s: np.ndarray
    anchors: np.ndarray  # (N, d): the node's demonstration point
    gamma: float


@dataclass(frozen=True)
class Elastic:
    """f(x) = sum_d x_d^T H x_d - 2 x_d^T b_d + c0, with x of shape (N, d).

    H : sparse (N, N), banded; b : array, shape (N, d); c0 : float.
    """

    H: sp.csc_matrix
    b: np.ndarray
    c0: float
    node_of: np.ndarray  # (S,) node index of every sample


def demos_of(problem: Problem) -> Demos:
    """Stack the demonstrations and compute each node's anchor (docs/engine.md)."""
    n = problem.n_nodes
    samples, weights, params, anchors, total_w = [], [], [], np.zeros((n, problem.dim)), 0.0
    grid = np.linspace(0.0, 1.0, n)
    for demo in problem.demonstrations:
        pts = np.asarray(demo.points, dtype=float)
        m = len(pts)
        if demo.times is not None:
            t = np.asarray(demo.times, dtype=float)
            s = (t - t[0]) / (t[-1] - t[0])
        else:
            s = np.arange(m) / (m - 1)
        samples.append(pts)
        weights.append(np.full(m, demo.weight))
        params.append(s)
        anchors += demo.weight * np.column_stack(
            [np.interp(grid, s, pts[:, k]) for k in range(pts.shape[1])]
        )
        total_w += demo.weight
        del m
    w = np.concatenate(weights)
    gamma = 1.0 / float(w.sum()) if problem.normalize else 1.0
    return Demos(np.vstack(samples), w, np.concatenate(params), anchors / total_w, gamma)


def time_association(demos: Demos, n: int) -> np.ndarray:
    """Node of each sample by its parameter: floor(s (N - 1) + 0.5)."""
    return np.minimum(np.floor(demos.s * (n - 1) + 0.5).astype(np.int64), n - 1)


def nearest_association(demos: Demos, x: np.ndarray) -> np.ndarray:
    """Node nearest to each sample (Euclidean; ties to the lower index)."""
    d2 = ((demos.samples[:, None, :] - x[None, :, :]) ** 2).sum(axis=2)
    return np.argmin(d2, axis=1)


def gram_bands(n: int, stencil: tuple[float, ...]) -> list[np.ndarray]:
    """Diagonals 0..len(stencil)-1 of D^T D for the difference operator D with `stencil`
    (rows r = 0..n-len(stencil), D[r, r + i] = stencil[i]), without forming D."""
    k = len(stencil)
    rows = n - k + 1
    bands = []
    for off in range(k):
        band = np.zeros(n - off)
        for i in range(k - off):
            # entry (r + i, r + i + off) gets stencil[i] * stencil[i + off] for every row r
            band[i : i + rows] += stencil[i] * stencil[i + off]
        bands.append(band)
    return bands


def _banded_csc(bands: list[np.ndarray], n: int) -> sp.csc_matrix:
    """The symmetric matrix with diagonals bands[0], bands[1], bands[2] (and their mirrors)
    as CSC, from index arithmetic (sp.diags is slow for the small problems served)."""
    # column j holds rows j + o, o = -2..2, where 0 <= j + o < n: a grid (n, 5) read
    # row by row lists every column's entries in ascending row order
    offs = np.arange(-2, 3)
    rows = np.arange(n)[:, None] + offs[None, :]
    grid = np.zeros((n, 5))
    for k, o in enumerate(offs.tolist()):
        if abs(o) < n:
            band = bands[abs(o)][: n - abs(o)]
            grid[max(0, -o) : n - max(0, o), k] = band  # column j = row - o of entry (row, j)
    # entries outside the matrix, and zeros (no bending: a tridiagonal pattern, a narrower
    # band downstream), are left out
    keep = (rows >= 0) & (rows < n) & (grid != 0.0)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(keep.sum(axis=1), out=indptr[1:])
    return sp.csc_matrix((grid[keep], rows[keep], indptr), shape=(n, n))


def elastic(problem: Problem, demos: Demos, node_of: np.ndarray) -> Elastic:
    """Assemble H, b and c0 for a given association of samples to nodes.

    H = gamma W + stretch D1'D1 + bend D2'D2 is pentadiagonal; it is built from its bands.
    """
    n = problem.n_nodes
    g = demos.gamma
    wsum = np.bincount(node_of, weights=demos.weights, minlength=n)
    bands = [g * wsum, np.zeros(n - 1), np.zeros(n - 2)]
    for weight, stencil in ((problem.stretch, (-1.0, 1.0)), (problem.bend, (1.0, -2.0, 1.0))):
        if weight:
            for off, band in enumerate(gram_bands(n, stencil)):
                bands[off] += weight * band
    H = _banded_csc(bands, n)
    b = np.zeros((n, problem.dim))
    np.add.at(b, node_of, g * demos.weights[:, None] * demos.samples)
    c0 = g * float((demos.weights * (demos.samples**2).sum(axis=1)).sum())
    return Elastic(H, b, c0, node_of)


def energies(problem: Problem, demos: Demos, node_of: np.ndarray, x: np.ndarray) -> dict:
    """The three terms of the objective at x (shape (N, d)), computed directly."""
    resid = demos.samples - x[node_of]
    approximation = demos.gamma * float((demos.weights * (resid**2).sum(axis=1)).sum())
    stretching = problem.stretch * float((np.diff(x, axis=0) ** 2).sum())
    bending = problem.bend * float((np.diff(x, n=2, axis=0) ** 2).sum())
    return {"approximation": approximation, "stretching": stretching, "bending": bending}


def objectives(problem: Problem, demos: Demos, node_of: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """The objective (sum of the three energies) at each of several x, shape (S, N, d)."""
    resid = demos.samples[None] - xs[:, node_of]
    approximation = demos.gamma * ((resid**2).sum(axis=2) @ demos.weights)
    stretching = problem.stretch * (np.diff(xs, axis=1) ** 2).sum(axis=(1, 2))
    bending = problem.bend * (np.diff(xs, n=2, axis=1) ** 2).sum(axis=(1, 2))
    return approximation + stretching + bending
