"""The L1 balls of a QP, encoded with auxiliary variables, as one flat set of arrays.

A ball ||z_D - e||_1 <= b is the rows z_d - t_d <= e_d, z_d + t_d >= e_d and sum t <= b;
the polish, the eliminated factorization and the homotopy judge every ball at once
through these arrays instead of ball by ball.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
