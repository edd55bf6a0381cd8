"""A Problem compiled once into QP building blocks, then re-solved under new bounds.

The variable is z = x - anchors (node-major within each dimension block: index d*N + i),
so the large constant of the positions does not cancel in the solver. Point and obstacle
constraints are `Spec`s; a structure (which specs are present and how each is encoded)
maps to one cached QP (springline.engine.qp), so sweeps and families only update bounds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, overload

import numpy as np
import scipy.sparse as sp

from springline.schemas import BoxObstacle, Problem

from . import geometry
from .assembly import Demos
from .errors import InfeasibleError, InvalidProblemError
from .objective import Objective
from .qp import INF, QP, FlatBlocks, QPResult

CRITICAL_REL = 1e-6
MANY_NEW_ROWS = 8  # a lazy round adding more constraints starts at the interior point


class Spec(NamedTuple):
    """One constraint ||x_node - centre||_norm over dims <= b (b = radius + perturbation)."""

    cid: str
    kind: str  # point | obstacle
    node: int
    dims: np.ndarray
    e: np.ndarray  # centre in z coordinates (centre - anchor) over dims
    norm: str
    radius: float
    obstacle: int = -1  # index of the obstacle, for obstacle specs


class SpecTable(Sequence[Spec]):
    """Every spec of a problem: the point constraints, then one obstacle constraint per
    obstacle and node, made on access (a problem of N nodes has N per obstacle, and a
    solve touches only the few its pruning keeps)."""

    def __init__(
        self, points: list[Spec], obstacle_ids: list[str], D: np.ndarray, odims: np.ndarray
    ) -> None:
        self.points = points
        self.ids = obstacle_ids
        self.D = D
        self.odims = odims
        self.n = D.shape[1] if D.ndim == 2 else 0
        self.zero = np.zeros(len(odims))

    def __len__(self) -> int:
        return len(self.points) + len(self.ids) * self.n

    @overload
    def __getitem__(self, i: int) -> Spec: ...

    @overload
    def __getitem__(self, i: slice) -> list[Spec]: ...

    def __getitem__(self, i: int | slice) -> Spec | list[Spec]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        i = int(i)
        if i < 0:
            i += len(self)
        if i < len(self.points):
            return self.points[i]
        k, j = divmod(i - len(self.points), self.n)
        if not (0 <= k < len(self.ids)):
            raise IndexError(i)
        r = float(self.D[k, j])
        return Spec(f"obstacle:{self.ids[k]}:{j}", "obstacle", j, self.odims, self.zero, "l1", r, k)


@dataclass(frozen=True)
class HalfSpace:
    """h . x_node >= g over the obstacle dims, keeping one segment end clear of an obstacle."""

    obstacle: int
    segment: int
    node: int
    h: np.ndarray
    g: float


class RowRanges(Sequence[np.ndarray]):
    """The rows of each spec position, as views of one arange made on access (a structure
    of N obstacle constraints would otherwise hold N small arrays it rarely reads)."""

    def __init__(self, rows: np.ndarray, start: np.ndarray, width: np.ndarray) -> None:
        self.rows = rows
        self.start = start.tolist()
        self.stop = (start + width).tolist()

    def __len__(self) -> int:
        return len(self.start)

    @overload
    def __getitem__(self, i: int) -> np.ndarray: ...

    @overload
    def __getitem__(self, i: slice) -> list[np.ndarray]: ...

    def __getitem__(self, i: int | slice) -> np.ndarray | list[np.ndarray]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        return self.rows[self.start[i] : self.stop[i]]


@dataclass
class Structure:
    """The constraint rows of one structure, with bounds affine in each spec's b."""

    qp: QP
    specs: list[int]  # indices into Compiled.specs, in row order
    encodings: list[str]
    spec_rows: RowRanges  # rows whose multiplier matters for each spec
    spec_all: RowRanges  # every row of each spec (for infeasibility certificates)
    halfspaces: list[HalfSpace]
    hs_rows: np.ndarray
    l_const: np.ndarray
    u_const: np.ndarray
    l_coef: np.ndarray
    u_coef: np.ndarray
    row_spec: np.ndarray  # spec position (index into `specs`) of each row, -1 for none
    dual_rows: np.ndarray  # spec_rows concatenated
    dual_starts: np.ndarray  # where each spec's rows start in dual_rows
    dual_kind: np.ndarray  # 0: l1 sum row, 1: pinned L1 (smallest multiplier), 2: sum
    block_of: np.ndarray  # index into qp.blocks of each l1-encoded spec position, else -1
    spec_array: np.ndarray  # `specs` as an array (ascending: points, then obstacles)

    def dual_arrays(self, y: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dual of every spec present and whether it is unique, from the row multipliers
        (arrays in the order of `specs`)."""
        if not self.specs:
            return np.zeros(0), np.zeros(0, dtype=bool)
        a = np.abs(y[self.dual_rows])
        total = np.add.reduceat(a, self.dual_starts)
        top = np.maximum.reduceat(a, self.dual_starts)
        first = y[self.dual_rows[self.dual_starts]]
        kind = self.dual_kind
        dual = np.where(kind == 0, np.maximum(first, 0.0), np.where(kind == 1, top, total))
        unique = (kind == 0) | (b[self.spec_array] > 0)
        return dual, unique

    def duals(self, y: np.ndarray, b: np.ndarray) -> dict[int, tuple[float, bool]]:
        """Dual (and whether it is unique) of every spec present, from the row multipliers."""
        dual, unique = self.dual_arrays(y, b)
        return dict(zip(self.specs, zip(dual.tolist(), unique.tolist(), strict=True), strict=True))

    def bounds(self, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds for b (indexed like Compiled.specs)."""
        bs = (
            np.where(self.row_spec >= 0, b[np.asarray(self.specs)[self.row_spec]], 0.0)
            if len(self.specs)
            else np.zeros(len(self.row_spec))
        )
        return self.l_const + self.l_coef * bs, self.u_const + self.u_coef * bs


@dataclass
class Solution:
    """One solve: positions, duals per spec, the structure it ran on."""

    x: np.ndarray
    z: np.ndarray
    duals: dict[int, tuple[float, bool]]  # spec index -> (dual, unique)
    hs_duals: np.ndarray
    structure: Structure
    included: frozenset[int]
    halfspaces: tuple[HalfSpace, ...]
    qp: QPResult
    stats: dict = field(default_factory=dict)
    dual_values: np.ndarray = field(default_factory=lambda: np.zeros(0))  # as `duals`, in the
    dual_unique: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # order
    # of structure.specs: the documents read them as arrays


class Compiled:
    """A Problem with its objective assembled and its constraints enumerated."""

    def __init__(self, problem: Problem, demos: Demos, objective: Objective) -> None:
        self.problem = problem
        self.demos = demos
        self.objective = objective
        self.el = objective.el
        self.n = problem.n_nodes
        self.d = problem.dim
        self.anchors = demos.anchors
        extent = np.ptp(demos.samples, axis=0).max() if len(demos.samples) > 1 else 1.0
        self.scale = float(max(extent, np.abs(demos.samples).max(), 1e-12))
        self.tol = 1e-9 * self.scale
        self.odims = np.asarray(problem.obstacle_dim_list, dtype=np.int64)
        self.shapes = [_shape(o, self.odims) for o in problem.obstacles]
        points: list[Spec] = []
        for c in problem.constraints:
            j = problem.node_index(c.node)
            dims = np.asarray(sorted(c.dims) if c.dims is not None else range(self.d))
            centre = np.asarray(c.center, dtype=float)[dims]
            points.append(
                Spec(c.id, "point", j, dims, centre - self.anchors[j, dims], c.norm, c.radius)
            )
        self.point_specs: list[int] = list(range(len(points)))
        self.obstacle_D = np.zeros((len(self.shapes), self.n))
        anchors_o = self.anchors[:, self.odims]
        for k, (o, shape) in enumerate(zip(problem.obstacles, self.shapes, strict=True)):
            D = geometry.l1_distance(shape, anchors_o)
            inside = np.flatnonzero(D <= 0)
            if len(inside):
                raise InvalidProblemError(
                    [
                        (
                            ("obstacles", k),
                            f"the demonstration at node {int(inside[0])} lies on or "
                            f"in obstacle {o.id!r}: the method needs demonstrations that avoid it",
                        )
                    ]
                )
            self.obstacle_D[k] = D
        n_p, n_o = len(points), len(self.shapes)
        self.obstacle_specs = n_p + np.arange(n_o * self.n, dtype=np.int64).reshape(n_o, self.n)
        self.specs = SpecTable(
            points, [o.id for o in problem.obstacles], self.obstacle_D, self.odims
        )
        one_dim = len(self.odims) == 1
        self.radii = np.concatenate([[sp.radius for sp in points], self.obstacle_D.ravel()])
        self._always_bounds = np.concatenate(
            [
                [len(sp.dims) == 1 or sp.norm == "linf" for sp in points],
                np.full(n_o * self.n, one_dim),
            ]
        ).astype(bool)
        self._pinned_l1 = np.concatenate(
            [
                [sp.norm == "l1" and len(sp.dims) > 1 for sp in points],
                np.full(n_o * self.n, not one_dim),
            ]
        ).astype(bool)
        self.layout = objective.layout
        self._q_z = objective.q_z
        self._cache: dict[tuple, Structure] = {}
        self._last: tuple[Structure, np.ndarray, np.ndarray] | None = None

    # ----------------------------------------------------------------- structures

    def encoding(self, s: int, b: float) -> str:
        """`bounds` (one row per dim) or `l1` (auxiliary t variables)."""
        return "bounds" if self._always_bounds[s] or b <= 0.0 else "l1"

    def structure(self, present: list[int], b: np.ndarray, hs: tuple[HalfSpace, ...]) -> Structure:
        """The cached structure for these specs (with encodings implied by b) and half-spaces."""
        pres = np.asarray(present, dtype=np.int64)
        l1 = ~self._always_bounds[pres] & (b[pres] > 0.0)
        key = (pres.tobytes(), l1.tobytes(), tuple((h.obstacle, h.segment, h.node) for h in hs))
        st = self._cache.get(key)
        if st is None:
            st = self._build(present, l1, hs)
            if len(self._cache) > 16:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = st
        return st

    def _build(self, present: list[int], is_l1: np.ndarray, hs: tuple[HalfSpace, ...]) -> Structure:
        """Constraint rows of these specs, each spec's rows contiguous: `bounds` gives one row
        per dim (l = u = e, moving with -b / +b); `l1` gives k rows z - t <= e, k rows
        z + t >= e and the sum row sum t <= b over k new auxiliary columns."""
        n, nz = self.n, self.n * self.d
        pres = np.asarray(present, dtype=np.int64)
        ns = len(pres)
        n_p = len(self.point_specs)
        points = [self.specs[int(s)] for s in pres[pres < n_p]]
        obs = pres[pres >= n_p]
        if len(points) + len(obs) != ns or np.any(np.diff((pres >= n_p).astype(int)) < 0):
            raise ValueError("point specs must come before obstacle specs")
        # obstacle specs are all alike (the anchor's L1 ball over odims): arrays, no objects
        k_o = len(self.odims)
        ks = np.concatenate([[len(sp.dims) for sp in points], np.full(len(obs), k_o)]).astype(
            np.int64
        )
        encodings = ["l1" if x else "bounds" for x in is_l1.tolist()]
        nodes = np.concatenate([[sp.node for sp in points], (obs - n_p) % n]).astype(np.int64)
        nrows = np.where(is_l1, 2 * ks + 1, ks)
        row0 = np.concatenate([[0], np.cumsum(nrows)]).astype(np.int64)
        n_t = np.where(is_l1, ks, 0)
        t_start = nz + np.concatenate([[0], np.cumsum(n_t)])[:-1].astype(np.int64)
        n_var = nz + int(n_t.sum())
        m_spec = int(row0[-1])
        m = m_spec + len(hs)
        empty = np.zeros(0, dtype=np.int64)
        D = np.concatenate([sp.dims for sp in points] + [np.tile(self.odims, len(obs))])
        D = D.astype(np.int64) if ns else empty
        E = np.concatenate([sp.e for sp in points] + [np.zeros(k_o * len(obs))]).astype(float)
        owner = np.repeat(np.arange(ns), ks)
        within = np.arange(len(D)) - np.repeat(np.cumsum(ks) - ks, ks)
        zc = D * n + nodes[owner]
        l_const = np.zeros(m)
        u_const = np.zeros(m)
        l_coef = np.zeros(m)
        u_coef = np.zeros(m)
        row_spec = np.full(m, -1, dtype=np.int64)
        fb = ~is_l1[owner]  # flat entries of bounds specs
        fl = ~fb
        r_b = row0[owner[fb]] + within[fb]
        l_const[r_b] = u_const[r_b] = E[fb]
        l_coef[r_b], u_coef[r_b] = -1.0, 1.0
        row_spec[r_b] = owner[fb]
        o_l = owner[fl]
        r_minus = row0[o_l] + within[fl]
        r_plus = r_minus + ks[o_l]
        r_sum = row0[o_l] + 2 * ks[o_l]
        tc = t_start[o_l] + within[fl]
        l_const[r_minus], u_const[r_minus] = -INF, E[fl]
        l_const[r_plus], u_const[r_plus] = E[fl], INF
        sums = row0[:-1][is_l1] + 2 * ks[is_l1]
        l_const[sums] = -INF
        u_coef[sums] = 1.0
        row_spec[sums] = np.flatnonzero(is_l1)
        rows = [r_b, r_minus, r_minus, r_plus, r_plus, r_sum]
        cols = [zc[fb], zc[fl], tc, zc[fl], tc, tc]
        vals = [np.ones(len(r_b)), np.ones(len(tc)), -np.ones(len(tc))] + [np.ones(len(tc))] * 3
        hs_rows = np.arange(m_spec, m, dtype=np.int64)
        for r, h in zip(hs_rows, hs, strict=True):
            rows.append(np.full(len(self.odims), r))
            cols.append(self.odims * n + h.node)
            vals.append(np.asarray(h.h, dtype=float))
            l_const[r] = h.g - float(h.h @ self.anchors[h.node, self.odims])
            u_const[r] = INF
        A = _csr(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), (m, n_var))
        rows_all = np.arange(m_spec + 1, dtype=np.int64)
        spec_all = RowRanges(rows_all, row0[:-1], nrows)
        # the multiplier of an l1 spec is its sum row's; of a bounds spec, its rows'
        lens = np.where(is_l1, 1, ks)
        first = np.where(is_l1, row0[:-1] + 2 * ks, row0[:-1])
        spec_rows = RowRanges(rows_all, first, lens)
        dual_starts = (np.cumsum(lens) - lens).astype(np.int64)
        dual_rows = np.repeat(first - dual_starts, lens) + np.arange(int(lens.sum()))
        # the L1 balls, flat: one entry per auxiliary variable, balls in spec order
        ball_of = np.cumsum(is_l1) - 1  # index among the balls of each l1 spec
        blocks = FlatBlocks.from_arrays(
            zc[fl], tc, E[fl], r_minus, r_plus, ball_of[o_l].astype(np.int64), sums
        )
        P = self.objective.P(n_var)
        q = np.concatenate([self._q_z, np.zeros(n_var - nz)])
        var_node = np.concatenate([np.arange(nz) % n, nodes[owner[fl]]])
        kind = np.where(is_l1, 0, np.where(self._pinned_l1[pres] if ns else False, 1, 2))
        return Structure(
            QP(P, q, A, blocks, var_node, self.layout),
            list(present),
            encodings,
            spec_rows,
            spec_all,
            list(hs),
            hs_rows,
            l_const,
            u_const,
            l_coef,
            u_coef,
            row_spec,
            dual_rows.astype(np.int64),
            dual_starts,
            kind.astype(np.int64),
            np.where(is_l1, np.cumsum(is_l1) - 1, -1).astype(np.int64),
            pres,
        )

    # ----------------------------------------------------------------- solving

    def solve_once(
        self,
        present: list[int],
        b: np.ndarray,
        hs: tuple[HalfSpace, ...],
        deadline: float | None,
        *,
        active_set: bool = True,
    ) -> Solution:
        """Solve with exactly these constraints present; refuse when infeasible.

        `active_set=False` skips the exact active-set start (left to the cold start, PIQP),
        for a guess too far from the answer, such as a round that added many constraints."""
        st = self.structure(present, b, hs)
        lo, up = st.bounds(b)
        guess = None if st.qp.warm else self._guess(st, b)
        res = st.qp.solve(lo, up, deadline, guess=guess, active_set=active_set)
        if res.status == "infeasible":
            raise self._infeasible(st, res)
        self._last = (st, res.v, res.y)
        z = res.v[: self.n * self.d]
        x = z.reshape(self.d, self.n).T + self.anchors
        dual, unique = st.dual_arrays(res.y, b)
        duals = dict(zip(st.specs, zip(dual.tolist(), unique.tolist(), strict=True), strict=True))
        hs_duals = np.abs(res.y[st.hs_rows]) if len(st.hs_rows) else np.zeros(0)
        obstacles = frozenset(st.spec_array[st.spec_array >= len(self.point_specs)].tolist())
        return Solution(x, z, duals, hs_duals, st, obstacles, hs, res, {}, dual, unique)

    def _guess(self, st: Structure, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A starting point for a structure: the last answer of any structure mapped onto
        this one (multipliers carried over by constraint), or the unconstrained optimum.
        A pinned L1 ball opened to a small radius starts where it will end: moved by the
        radius along its largest multiplier, that multiplier now the ball's."""
        nz = self.n * self.d
        m = st.qp.A_csr.shape[0]
        v = np.zeros(st.qp.n)
        y = np.zeros(m)
        if self._last is None:
            v[:nz] = self._unconstrained()
        else:
            prev, pv, py = self._last
            v[:nz] = pv[:nz]
            where = {s: i for i, s in enumerate(prev.specs)}
            for pos, s in enumerate(st.specs):
                i = where.get(s)
                if i is None:
                    continue
                if prev.encodings[i] == st.encodings[pos]:
                    y[st.spec_all[pos]] = py[prev.spec_all[i]]
                elif st.encodings[pos] == "l1" and self.specs[s].norm == "l1":
                    self._opened_ball(st, pos, b[s], py[prev.spec_all[i]], v, y)
            hs_prev = {
                (h.obstacle, h.segment, h.node): r
                for h, r in zip(prev.halfspaces, prev.hs_rows, strict=True)
            }
            for h, r in zip(st.halfspaces, st.hs_rows, strict=True):
                r0 = hs_prev.get((h.obstacle, h.segment, h.node))
                if r0 is not None:
                    y[r] = py[r0]
        F = st.qp.flat
        v[F.t] = np.abs(v[F.z] - F.e)
        return v, y

    def _opened_ball(
        self, st: Structure, pos: int, b: float, nu: np.ndarray, v: np.ndarray, y: np.ndarray
    ) -> None:
        """Guess for an L1 ball that was pinned (multipliers nu of x_d = e_d, one per dim)
        and now has radius b > 0: its optimum moves by b along the largest |nu_d|."""
        blk = st.qp.flat.block(int(st.block_of[pos]))
        top = int(np.argmax(np.abs(nu)))
        lam = float(abs(nu[top]))
        if lam == 0.0:
            return
        v[blk.z_cols] = blk.e
        v[blk.z_cols[top]] += np.sign(nu[top]) * b
        y[blk.sum_row] = lam
        y[blk.minus_rows] = 0.5 * (nu + lam)
        y[blk.plus_rows] = 0.5 * (nu - lam)

    def _unconstrained(self) -> np.ndarray:
        """z minimising the objective alone (zeros when that is not unique)."""
        return self.objective.unconstrained()

    def duals_along(self, s: int, enc: str, ys: np.ndarray) -> np.ndarray:
        """The dual of spec s from its rows' multipliers, for many samples at once (rows of
        ys: one sample each); as `Structure.duals` judges it."""
        spec = self.specs[s]
        if enc == "l1":
            return np.maximum(ys[:, 0], 0.0)
        a = np.abs(ys)
        if spec.norm == "l1" and len(spec.dims) > 1:  # pinned L1: smallest multiplier
            return a.max(axis=1)
        return a.sum(axis=1)

    def _infeasible(self, st: Structure, res: QPResult) -> InfeasibleError:
        cert = res.certificate if res.certificate is not None else np.zeros(0)
        ids: list[str] = []
        if len(cert) and np.abs(cert).max() > 0:
            # an interior-point certificate carries noise near 1e-5 of its largest entry
            big = np.abs(cert) > 1e-3 * np.abs(cert).max()
            for pos, s in enumerate(st.specs):
                if big[st.spec_all[pos]].any():
                    ids.append(self.specs[s].cid)
            for k, h in enumerate(st.halfspaces):
                if big[st.hs_rows[k]]:
                    ids.append(f"segment:{self.problem.obstacles[h.obstacle].id}:{h.segment}")
        ids = list(dict.fromkeys(ids))
        detail = "no reproduction satisfies the constraints"
        if ids:
            detail += ": " + ", ".join(ids[:20]) + (" ..." if len(ids) > 20 else "")
        return InfeasibleError(detail, ids)

    def solve_lazy(
        self,
        b: np.ndarray,
        included: frozenset[int],
        hs: tuple[HalfSpace, ...],
        *,
        prune: bool,
        segments: bool,
        deadline: float | None,
        without: int | None = None,
    ) -> Solution:
        """Solve with the point constraints (all but `without`) and `included` obstacle
        constraints; add every violated obstacle constraint (and segment half-space) and
        re-solve until none is."""
        points = [s for s in self.point_specs if s != without]
        included = set(included) if prune else set(self.obstacle_specs.ravel().tolist())
        hs_list = list(hs)
        rounds = 0
        iters = 0
        setup_ms = solve_ms = 0.0
        # constraints the last round added; with no answer yet to start from, the guess is
        # the unconstrained optimum and every obstacle constraint present is new to it
        fresh = len(included) if self._last is None else 0
        while True:
            present = points + sorted(included)
            sol = self.solve_once(
                present, b, tuple(hs_list), deadline, active_set=fresh <= MANY_NEW_ROWS
            )
            rounds += 1
            iters += sol.qp.iterations
            setup_ms += sol.qp.setup_ms
            solve_ms += sol.qp.solve_ms
            added = False
            if self.shapes:
                off = np.abs(sol.x[:, self.odims] - self.anchors[:, self.odims]).sum(axis=1)
                before = len(included)
                for k in range(len(self.shapes)):
                    bk = b[self.obstacle_specs[k]]
                    bad = np.flatnonzero(off > bk + self.tol)
                    for j in bad:
                        s = int(self.obstacle_specs[k, j])
                        if s not in included:
                            included.add(s)
                            added = True
                fresh = len(included) - before
                # segments are judged only at the exact optimum of the current segment set
                # (no obstacle constraint violated): the same optimum whether or not the
                # obstacle constraints were pruned, so the same rows, so pruning stays exact
                if segments and not added:
                    added = self._add_halfspaces(sol.x, hs_list)
            if not added:
                break
        sol.stats = {
            "rounds": rounds,
            "iterations": iters,
            "setup_ms": setup_ms,
            "solve_ms": solve_ms,
        }
        return sol

    def penetrating(self, x: np.ndarray, have: set[tuple[int, int]]) -> list[tuple[int, int]]:
        """(obstacle, segment) pairs whose segment of x enters the obstacle, beyond `have`."""
        xo = x[:, self.odims]
        p, q = xo[:-1], xo[1:]
        seg_lo, seg_hi = np.minimum(p, q), np.maximum(p, q)
        out = []
        for k, shape in enumerate(self.shapes):
            # only segments whose bounding box meets the shape's can enter it
            lo, hi = geometry.bounding_box(shape)
            near = np.flatnonzero(np.all((seg_hi > lo) & (seg_lo < hi), axis=1))
            if not len(near):
                continue
            inside = geometry.segment_penetrates(shape, p[near], q[near], self.tol)
            out += [(k, int(j)) for j in near[inside] if (k, int(j)) not in have]
        return out

    def _add_halfspaces(self, x: np.ndarray, hs_list: list[HalfSpace]) -> bool:
        """Add the half-space rows of every segment of x that enters an obstacle."""
        ao = self.anchors[:, self.odims]
        pairs = self.penetrating(x, {(h.obstacle, h.segment) for h in hs_list})
        for k, j in pairs:
            try:
                h, g = geometry.separating_halfspace(self.shapes[k], ao[j], ao[j + 1])
            except ValueError:
                oid = self.problem.obstacles[k].id
                raise InfeasibleError(
                    f"segment {j}-{j + 1} of the demonstration meets obstacle {oid!r}, so it "
                    "cannot be kept clear by convex means: add nodes, or set segment_clearance "
                    "to false",
                    [f"obstacle:{oid}:{j}", f"obstacle:{oid}:{j + 1}"],
                ) from None
            hs_list.append(HalfSpace(k, j, j, h, g))
            hs_list.append(HalfSpace(k, j, j + 1, h, g))
        return bool(pairs)


def _csr(rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, shape: tuple[int, int]):
    """A CSR matrix from unique (row, col) entries, in canonical order, without scipy's
    coordinate conversion (which costs more than the structure it builds for small QPs).
    Indices come as int32 when they fit, as scipy would store them (it converts otherwise).
    The structures' entries come with each row's columns ascending already: a stable sort
    by row alone orders them (one pass where a lexsort makes two), checked."""
    order = np.argsort(rows, kind="stable")
    r, c = rows[order], cols[order]
    if np.any((r[1:] == r[:-1]) & (c[1:] <= c[:-1])):
        order = np.lexsort((cols, rows))
        c = cols[order]
    index = np.int32 if max(*shape, len(rows)) < 2**31 else np.int64
    indptr = np.zeros(shape[0] + 1, dtype=index)
    np.cumsum(np.bincount(rows, minlength=shape[0]), out=indptr[1:])
    return sp.csr_matrix((vals[order], c.astype(index), indptr), shape=shape)


def _shape(o, odims: np.ndarray) -> geometry.Shape:
    if isinstance(o, BoxObstacle):
        return geometry.Box(np.asarray(o.min, float)[odims], np.asarray(o.max, float)[odims])
    return geometry.Sphere(np.asarray(o.center, float)[odims], float(o.radius))
