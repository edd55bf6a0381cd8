"""The start of a cold solve: PIQP (a proximal interior-point QP solver), then the polish.

PIQP lands within about 1e-7 of the optimum in 10-20 iterations whatever the number of
constraints; that is close enough for the exact active-set polish (polish.py), which
then gives the exact answer and its duals. Rows with l = u go to PIQP as equalities
A x = b, rows with both bounds infinite (freed) are left out, every other row is a
two-sided inequality h_l <= G x <= h_u. One solver is set up per structure and pattern
of equalities and freed rows, then only its bounds are updated.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import piqp
import scipy.sparse as sp

from .blocks import FlatBlocks

BIG = 1e29  # a bound at or beyond this is infinite (the QP's INF is 1e30)
MAX_ITER = 200
MAX_FACET_DIMS = 4  # L1 balls up to this many dimensions go to PIQP as their 2^k facets


@dataclass
class Started:
    """What the start delivered: a near-optimal (v, y), or an infeasibility certificate."""

    status: str  # optimal | infeasible
    v: np.ndarray
    y: np.ndarray
    iterations: int
    certificate: np.ndarray | None = None


class StartFailed(Exception):
    """PIQP gave no usable answer (numerics, iteration limit): the caller falls back."""


class Facets:
    """The L1 balls of a QP as their facets s'(z - e) <= b over the positions alone, and
    the rows outside any ball ("plain"), for a PIQP problem without auxiliary variables:
    half the variables and none of the sign rows, so each Newton system is smaller."""

    def __init__(self, A: sp.csr_matrix, flat: FlatBlocks, nz: int) -> None:
        m = A.shape[0]
        in_ball = np.zeros(m, dtype=bool)
        in_ball[flat.minus] = in_ball[flat.plus] = in_ball[flat.sums] = True
        self.plain = np.flatnonzero(~in_ball)
        sub = A[self.plain]
        self.ok = not (sub.nnz and int(sub.indices.max()) >= nz)
        sizes = np.bincount(flat.seg, minlength=flat.nb)
        self.ok &= not (flat.nb and int(sizes.max()) > MAX_FACET_DIMS)
        self.A_plain = sub[:, :nz].tocsr()
        rows, cols, ents, vals, off, blk = [], [], [], [], [], []
        count = 0
        for k in np.unique(sizes).tolist() if self.ok else []:
            which = np.flatnonzero(sizes == k)
            entries = sizes[flat.seg] == k  # each ball's entries contiguous, balls in order
            zc = flat.z[entries].reshape(len(which), k)
            ent = np.flatnonzero(entries).reshape(len(which), k)
            e = flat.e[entries].reshape(len(which), k)
            signs = np.array(list(itertools.product((1.0, -1.0), repeat=k)))  # (2^k, k)
            nf = len(signs)
            r = count + np.arange(len(which) * nf).reshape(len(which), nf)
            rows.append(np.repeat(r.reshape(-1), k))
            cols.append(np.repeat(zc, nf, axis=0).reshape(-1))
            ents.append(np.repeat(ent, nf, axis=0).reshape(-1))
            vals.append(np.tile(signs, (len(which), 1)).reshape(-1))
            off.append((e @ signs.T).reshape(-1))
            blk.append(np.repeat(which, nf))
            count += len(which) * nf
        cat = np.concatenate
        coo = (cat(vals), (cat(rows), cat(cols))) if rows else ([], ([], []))
        self.G = sp.csr_matrix(coo, shape=(count, nz))
        # the same facets over the balls' flat entries, to give each sign row its multiplier
        coo = (cat(vals), (cat(rows), cat(ents))) if rows else ([], ([], []))
        self.S = sp.csr_matrix(coo, shape=(count, len(flat.z)))
        self.off = cat(off) if off else np.zeros(0)
        self.blk = cat(blk) if blk else np.zeros(0, dtype=np.int64)
        self.flat = flat
        self.nz = nz

    def bounds(self, l: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """l, u of the plain rows and the facets (a freed ball's facets are free)."""
        b = u[self.flat.sums][self.blk]
        hu = np.where(b >= BIG, INF_ROW, self.off + b)
        return np.concatenate([l[self.plain], np.full(len(hu), -INF_ROW)]), np.concatenate(
            [u[self.plain], hu]
        )

    def lift(self, x: np.ndarray, y_rows: np.ndarray, m: int, n: int):
        """(v, y) of the QP from PIQP's positions and its row multipliers (plain rows, then
        facets): t = |z - e|; a ball's multiplier is the sum of its facets' and each sign
        row's follows from stationarity in t."""
        F = self.flat
        v = np.zeros(n)
        v[: self.nz] = x
        v[F.t] = np.abs(x[F.z] - F.e)
        y = np.zeros(m)
        npl = len(self.plain)
        y[self.plain] = y_rows[:npl]
        w = np.maximum(y_rows[npl:], 0.0)
        lam = np.bincount(self.blk, weights=w, minlength=F.nb)
        mu = self.S.T @ w  # per flat entry: its ball's facets' w times their sign on it
        y[F.sums] = lam
        y[F.minus] = 0.5 * (mu + lam[F.seg])
        y[F.plus] = 0.5 * (mu - lam[F.seg])
        return v, y


INF_ROW = 1e30


class PiqpStart:
    """PIQP on one QP structure (P, q, A fixed; bounds l, u change per solve). With the L1
    balls (`flat`) and the number of positions `nz`, PIQP sees the balls as facets over
    the positions (Facets), else the rows as they are."""

    def __init__(
        self,
        P_upper: sp.csc_matrix,
        q: np.ndarray,
        A: sp.csr_matrix,
        flat: FlatBlocks | None = None,
        nz: int = 0,
    ) -> None:
        self.m, self.n = A.shape
        self.facets: Facets | None = None
        if flat is not None and flat.nb and nz:
            f = Facets(A, flat, nz)
            self.facets = f if f.ok else None
        if self.facets is not None:
            self.P = P_upper[:nz, :nz].tocsc()
            self.q = q[:nz]
            self.A = sp.vstack([self.facets.A_plain, self.facets.G], format="csr")
        else:
            self.P, self.q, self.A = P_upper, q, A
        self._solver: piqp.SparseSolver | None = None
        self._pattern: bytes | None = None
        self._ineq: np.ndarray | None = None

    def _setup(self, eq: np.ndarray, free: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        ineq = np.flatnonzero(~eq & ~free)
        eqr = np.flatnonzero(eq)
        s = piqp.SparseSolver()
        st = s.settings
        st.verbose = False
        st.max_iter = MAX_ITER
        st.eps_abs = 1e-9
        st.eps_rel = 1e-10
        st.eps_duality_gap_abs = 1e-9
        st.eps_duality_gap_rel = 1e-10
        A_eq = self.A[eqr].tocsc() if len(eqr) else None
        G = self.A[ineq].tocsc() if len(ineq) else None
        s.setup(
            self.P,
            self.q,
            A_eq,
            u[eqr] if len(eqr) else None,
            G,
            _inf(l[ineq]) if len(ineq) else None,
            _inf(u[ineq]) if len(ineq) else None,
        )
        self._solver, self._ineq = s, ineq

    def solve(self, l: np.ndarray, u: np.ndarray) -> Started:
        """PIQP's answer for bounds l, u in the QP's sign convention (y > 0 where the upper
        bound is active, y < 0 at the lower); raises StartFailed when it has none."""
        if self.facets is not None:
            l, u = self.facets.bounds(l, u)
        eq = (u - l) <= 1e-14 * (1.0 + np.abs(u))
        free = (l <= -BIG) & (u >= BIG)
        pattern = np.packbits(eq).tobytes() + np.packbits(free).tobytes()
        if self._solver is None or pattern != self._pattern:
            self._setup(eq, free, l, u)
            self._pattern = pattern
        else:
            ineq = self._ineq
            eqr = np.flatnonzero(eq)
            kw = {}
            if len(eqr):
                kw["b"] = u[eqr]
            if len(ineq):
                kw["h_l"], kw["h_u"] = _inf(l[ineq]), _inf(u[ineq])
            self._solver.update(**kw)
        s = self._solver
        assert s is not None and self._ineq is not None
        status = s.solve()
        res = s.result
        y = np.zeros(len(l))
        eqr = np.flatnonzero(eq)
        if len(eqr):
            y[eqr] = res.y
        y[self._ineq] = np.asarray(res.z_u) - np.asarray(res.z_l)
        if status == piqp.PIQP_PRIMAL_INFEASIBLE:
            cert = y
            if self.facets is not None:
                cert = self.facets.lift(np.zeros(self.facets.nz), y, self.m, self.n)[1]
            nan = np.full(self.n, np.nan)
            return Started("infeasible", nan, np.zeros(self.m), int(res.info.iter), cert)
        if status != piqp.PIQP_SOLVED:
            raise StartFailed(str(status))
        v = np.array(res.x, dtype=float)
        if self.facets is not None:
            v, y = self.facets.lift(v, y, self.m, self.n)
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(y))):
            raise StartFailed("not finite")
        return Started("optimal", v, y, int(res.info.iter))


def _inf(b: np.ndarray) -> np.ndarray:
    """Bounds with the QP's 1e30 as PIQP's infinity."""
    return np.where(np.abs(b) >= BIG, np.copysign(np.inf, b), b)
