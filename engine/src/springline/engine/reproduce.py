"""Reproductions at given perturbations: the two obstacle phases, u_upper and confidence.

Phase 1 solves with every obstacle constraint at its free-ball radius D_j and finds the
critical set; phase 2 holds the critical nodes to (1 - sigma_s) D_j (docs/engine.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .errors import SolverFailedError
from .homotopy import WalkFailed, u_upper_step, walk
from .model import CRITICAL_REL, Compiled, Solution
from .qp import INF

# A walk costs one KKT solve per piece and its pieces grow with N (every contact that
# changes is one), while a warm re-solve costs a few: walks are abandoned past these.
U_UPPER_EVENTS = 40
SWEEP_EVENTS_BASE = 20
SWEEP_EVENTS_PER_SAMPLE = 4
# A pinned L1 ball's walk starts just past the pin, where the ball has auxiliary variables;
# far enough that the moved coordinate is told apart from the ones at zero gap (1e-9).
PIN_OFFSET = 1e-8


@dataclass
class State:
    """A reproduction of a compiled problem: final solution, rhs vector b, critical set."""

    sol: Solution
    b: np.ndarray
    critical: frozenset[int]
    sigma: float
    rounds: int
    iterations: int
    setup_ms: float
    solve_ms: float


def base_b(c: Compiled) -> np.ndarray:
    """b = radius + perturbation of every spec at the problem's own values (obstacles: D)."""
    b = c.radii.copy()
    for pos, con in zip(c.point_specs, c.problem.constraints, strict=True):
        b[pos] = con.radius + con.perturbation
    return b


class Reproducer:
    """Re-solves one compiled problem under new point perturbations or obstacle levels."""

    def __init__(self, c: Compiled, deadline: float | None = None) -> None:
        self.c = c
        self.deadline = deadline
        self._phase1: dict[bytes, tuple[Solution, frozenset[int]]] = {}
        self._last: Solution | None = None

    def phase1(self, b: np.ndarray) -> tuple[Solution, frozenset[int]]:
        """Solve the paper's problem (every obstacle constraint at radius D, no segment rows);
        return it and the critical set."""
        key = b[self.c.point_specs].tobytes() if self.c.point_specs else b"-"
        hit = self._phase1.get(key)
        if hit is not None:
            return hit
        c = self.c
        start = self._last
        sol = c.solve_lazy(
            b,
            start.included if start else frozenset(),
            (),
            prune=c.problem.prune,
            segments=False,
            deadline=self.deadline,
        )
        critical: frozenset[int] = frozenset()
        if c.shapes:
            specs = sol.structure.spec_array
            obstacle = specs >= len(c.point_specs)  # the obstacle constraints present
            duals = sol.dual_values[obstacle]
            top = float(duals.max(initial=0.0))
            critical = frozenset(specs[obstacle][duals > CRITICAL_REL * max(1.0, top)].tolist())
        if len(self._phase1) > 256:
            self._phase1.clear()
        self._phase1[key] = (sol, critical)
        self._last = sol
        return sol, critical

    def reproduce(self, b_point: np.ndarray | None = None, sigma: float | None = None) -> State:
        """Reproduce with point rhs `b_point` (default: the problem's) at obstacle level sigma."""
        c = self.c
        b = base_b(c)
        if b_point is not None:
            b[c.point_specs] = b_point
        sigma = c.problem.obstacle_confidence if sigma is None else sigma
        sol1, critical = self.phase1(b)
        stats = dict(sol1.stats)
        sol = sol1
        b2 = b
        if c.shapes and sigma > 0:
            b2 = b.copy()
            if c.problem.obstacle_scope == "all":
                targets = c.obstacle_specs.ravel()
            else:
                targets = np.fromiter(critical, dtype=np.int64, count=len(critical))
            b2[targets] = (1.0 - sigma) * b[targets]
        segments = bool(c.shapes) and c.problem.segment_clearance
        if b2 is b and segments and not c.penetrating(sol1.x, set()):
            segments = False  # the paper's optimum already clears every segment: it is final
        if b2 is not b or segments:
            # the final problem: critical nodes held at (1 - sigma) D, and, with
            # segment_clearance, half-space rows added only where a segment would enter
            sol = c.solve_lazy(
                b2,
                sol1.included | critical,
                (),
                prune=c.problem.prune,
                segments=segments,
                deadline=self.deadline,
            )
            for k in ("rounds", "iterations", "setup_ms", "solve_ms"):
                stats[k] += sol.stats[k]
        b = b2
        self._last = sol
        return State(
            sol,
            b,
            critical,
            sigma,
            stats["rounds"],
            stats["iterations"],
            stats["setup_ms"],
            stats["solve_ms"],
        )

    def perturb(self, state: State, k: int, u: float) -> State:
        """Re-solve with point constraint k perturbed by u and every other bound as in
        `state` (the obstacle configuration, critical set included, held fixed): the
        perturbation analysis of the final problem, whose p*(u) is convex."""
        c = self.c
        b = state.b.copy()
        b[c.point_specs[k]] = c.problem.constraints[k].radius + u
        sol = c.solve_lazy(
            b,
            state.sol.included,
            state.sol.halfspaces,
            prune=c.problem.prune,
            segments=c.problem.segment_clearance,
            deadline=self.deadline,
        )
        st = sol.stats
        return State(
            sol,
            b,
            state.critical,
            state.sigma,
            st["rounds"],
            st["iterations"],
            st["setup_ms"],
            st["solve_ms"],
        )

    def dual_at(self, state: State, k: int, u: float) -> float:
        """Dual of point constraint k (position in point_specs) at perturbation u."""
        return self.perturb(state, k, u).sol.duals[self.c.point_specs[k]][0]

    def u_upper(self, k: int, state: State) -> tuple[float, float]:
        """Smallest u at which point constraint k becomes inactive, and its tolerance.

        Exactly, from the problem without constraint k (`_u_upper_relaxed`); where that
        optimum is not unique, by homotopy in the final structure, re-walked when a pruned
        constraint turns out to be needed on the way; by bracketing re-solves when the walk
        cannot be certified.
        """
        exact = self._u_upper_relaxed(k, state)
        if exact is not None:
            return exact
        fast = self._u_upper_homotopy(k, state)
        return fast if fast is not None else self._u_upper_bracket(k, state)

    def _u_upper_relaxed(self, k: int, state: State) -> tuple[float, float] | None:
        """u_upper as the distance of the relaxed optimum: with a strictly convex objective,
        the problem without constraint k has one optimum x'; constraint k's multiplier is
        zero exactly when x' satisfies it (then x' is the optimum: it is feasible and
        optimal for a relaxation), and no smaller radius admits x'. So the smallest
        inactive radius is ||x'_node - centre||, and u_upper = that - radius: one exact
        solve, where a walk needs a KKT solve per piece of the path."""
        c = self.c
        if c.layout.chol is None:  # the objective is not strictly convex: x' not unique
            return None
        s = c.point_specs[k]
        spec = c.specs[s]
        z = self._relaxed_in_place(k, state)
        if z is None:  # the relaxed optimum needs constraints the structure lacks
            z = c.solve_lazy(
                state.b,
                state.sol.included,
                state.sol.halfspaces,
                prune=c.problem.prune,
                segments=c.problem.segment_clearance,
                deadline=self.deadline,
                without=s,
            ).z
        gap = np.abs(z.reshape(c.d, c.n)[spec.dims, spec.node] - spec.e)
        dist = float(gap.sum() if spec.norm == "l1" else gap.max(initial=0.0))
        uu = dist - spec.radius
        return uu, 1e-12 * (c.scale + abs(uu)) + c.tol

    def _relaxed_in_place(self, k: int, state: State) -> np.ndarray | None:
        """z of the problem without point constraint k, solved on the final structure itself
        (k's rows freed, the polish warm-started from the final active set, no new
        structure), or None when that optimum is not certified: a pruned obstacle
        constraint or a segment it would need."""
        c = self.c
        sol = state.sol
        st = sol.structure
        pos = st.specs.index(c.point_specs[k])
        lo0, up0 = st.bounds(state.b)
        mine = st.row_spec == pos
        lo, up = lo0.copy(), up0.copy()
        lo[mine], up[mine] = -INF, INF
        # first by deleting k's rows from the final factorization; else a warm polish
        res = st.qp.solve_without(lo, up, mine, sol.qp.v, (lo0, up0))
        if res is None:
            try:
                res = st.qp.solve(lo, up, self.deadline, start=(sol.qp.v, sol.qp.y))
            except SolverFailedError:
                return None
        if res.status != "optimal":
            return None
        z = res.v[: c.n * c.d]
        if c.shapes and not self._certified(z.reshape(c.d, c.n).T + c.anchors, state.b, sol):
            return None
        return z

    def _u_upper_homotopy(self, k: int, state: State) -> tuple[float, float] | None:
        c = self.c
        s = c.point_specs[k]
        con = c.problem.constraints[k]
        start = con.perturbation
        if c.encoding(s, state.b[s]) == "bounds" and con.norm == "l1" and len(c.specs[s].dims) > 1:
            # a pinned L1 ball (its dual is only a bound): walk from just past the pin,
            # where the ball is encoded with auxiliary variables
            start = con.perturbation + PIN_OFFSET * c.scale
            state = self.perturb(state, k, start)
        for _ in range(10):
            sol = state.sol
            st = sol.structure
            pos = st.specs.index(s)
            lo, up = st.bounds(state.b)
            mine = st.row_spec == pos
            dl = np.where(mine, st.l_coef, 0.0)
            du = np.where(mine, st.u_coef, 0.0)
            step = u_upper_step(
                st.qp, lo, up, dl, du, sol.qp.v, sol.qp.y, st.spec_rows[pos], U_UPPER_EVENTS
            )
            if step is None:
                return None
            cand = start + step[0]
            tol = 1e-12 * (c.scale + abs(cand)) + (start - con.perturbation)
            if not c.shapes:
                return cand, tol
            # pruned constraints are not in the walk: the end point must satisfy them (then
            # it is the optimum of the full problem there, as a lazy re-solve would find)
            nz = c.n * c.d
            x_end = step[1][:nz].reshape(c.d, c.n).T + c.anchors
            if self._certified(x_end, state.b, sol):
                return cand, tol
            end = self.perturb(state, k, cand)
            if end.sol.included == sol.included and end.sol.halfspaces == sol.halfspaces:
                return cand, 1e-12 * (c.scale + abs(cand)) + (start - con.perturbation)
            # walk again from the start with the constraints the end point needed
            grown = State(end.sol, state.b, state.critical, state.sigma, 0, 0, 0.0, 0.0)
            state = self.perturb(grown, k, start)
        return None

    def sweep(
        self,
        k: int,
        state: State,
        us: np.ndarray,
        progress: Callable[[int, int], None] | None = None,
    ) -> list[tuple[np.ndarray, float]]:
        """(x, dual) of point constraint k at each perturbation in `us`, everything else
        as in `state`: read off the exact piecewise-affine path (one KKT solve per piece),
        re-solving only the samples the path cannot certify (a pruned constraint needed
        there, or a degenerate walk). `progress(done, len(us))` after each piece read and
        each sample re-solved."""
        c = self.c
        done = [0]

        def tick(n: int) -> None:
            done[0] += n
            if progress is not None and n:
                progress(done[0], len(us))

        s = c.point_specs[k]
        con = c.problem.constraints[k]
        u0 = con.perturbation
        out: list[tuple[np.ndarray, float] | None] = [None] * len(us)
        up = [i for i, u in enumerate(us) if u > u0]
        down = [i for i, u in enumerate(us) if u < u0]
        for i, u in enumerate(us):
            if u == u0:
                out[i] = (state.sol.x, state.sol.duals[s][0])
                tick(1)
        start = state
        if (
            up
            and c.encoding(s, state.b[s]) == "bounds"
            and con.norm == "l1"
            and len(c.specs[s].dims) > 1
        ):
            start = self.perturb(state, k, u0 + PIN_OFFSET * c.scale)  # leave the pin
        for idx, origin, sign in ((up, start, 1.0), (down, state, -1.0)):
            if idx:
                self._read_path(k, origin, us, idx, sign, out, tick)
        for i, u in enumerate(us):
            if out[i] is None:
                st = self.perturb(state, k, float(u))
                out[i] = (st.sol.x, st.sol.duals[s][0])
                tick(1)
        return out  # type: ignore[return-value]

    def _read_path(
        self,
        k: int,
        origin: State,
        us: np.ndarray,
        idx: list[int],
        sign: float,
        out: list,
        tick: Callable[[int], None] = lambda _n: None,
    ) -> None:
        c = self.c
        s = c.point_specs[k]
        con = c.problem.constraints[k]
        sol = origin.sol
        st = sol.structure
        pos = st.specs.index(s)
        enc = st.encodings[pos]
        lo, hi = st.bounds(origin.b)
        mine = st.row_spec == pos
        dl = sign * np.where(mine, st.l_coef, 0.0)
        du = sign * np.where(mine, st.u_coef, 0.0)
        b0 = origin.b[s]
        u_origin = b0 - con.radius
        steps = sorted((sign * (float(us[i]) - u_origin), i) for i in idx)
        nz = c.n * c.d
        rows = st.spec_rows[pos]
        try:
            pieces = walk(
                st.qp,
                lo,
                hi,
                dl,
                du,
                sol.qp.v,
                sol.qp.y,
                st.spec_rows[pos],
                s_max=steps[-1][0] + 1.0,
            )
            piece = next(pieces)
            events = 0
            group: list[tuple[float, int]] = []  # (step, sample) on the current piece

            def flush() -> None:
                """Every sample of the current piece at once: positions and this spec's
                multipliers are affine in the step along a piece."""
                if not group:
                    return
                t = np.maximum(np.array([g[0] for g in group]), 0.0) - piece.s0
                X = piece.v[None, :nz] + t[:, None] * piece.dv[None, :nz]
                X = X.reshape(len(t), c.d, c.n).transpose(0, 2, 1) + c.anchors
                ys = piece.y[None, rows] + t[:, None] * piece.dy[None, rows]
                duals = c.duals_along(s, enc, ys)
                read = 0
                for g, (_, i) in enumerate(group):
                    if c.shapes and not self._certified(X[g], origin.b, sol):
                        continue
                    out[i] = (X[g], float(duals[g]))
                    read += 1
                group.clear()
                tick(read)

            for done, (step, i) in enumerate(steps):  # done: samples read before this one
                while step > piece.s1:
                    flush()
                    piece = next(pieces)
                    events += 1
                    if events > SWEEP_EVENTS_BASE + SWEEP_EVENTS_PER_SAMPLE * done:
                        return  # cheaper to re-solve the remaining samples
                group.append((step, i))
            flush()
        except (WalkFailed, StopIteration):
            return

    def _certified(self, x: np.ndarray, b: np.ndarray, sol) -> bool:
        """No pruned obstacle constraint is violated and no segment enters an obstacle."""
        c = self.c
        off = np.abs(x[:, c.odims] - c.anchors[:, c.odims]).sum(axis=1)
        for k in range(len(c.shapes)):
            specs = c.obstacle_specs[k]
            bad = off > b[specs] + c.tol
            if any(int(sp) not in sol.included for sp in specs[bad]):
                return False
        if c.problem.segment_clearance:
            return not c.penetrating(x, {(h.obstacle, h.segment) for h in sol.halfspaces})
        return True

    def _u_upper_bracket(self, k: int, state: State) -> tuple[float, float]:
        """dual(u) is non-increasing and piecewise linear; from the last u with a positive
        dual, step to where its piece reaches zero, verify just below, bisect past kinks."""
        c = self.c
        con = c.problem.constraints[k]
        s = c.point_specs[k]
        r, u0 = con.radius, con.perturbation
        lam0 = state.sol.duals[s][0]
        # multipliers are exact to a fraction of the largest one in the problem
        top = max((d for d, _ in state.sol.duals.values()), default=0.0)
        lam_tol = 1e-8 * (1.0 + top)
        if lam0 <= lam_tol:
            return u0, 0.0
        lo, llo = u0, lam0
        hi: float | None = None
        width = max(r + u0, 1e-3 * c.scale)
        tol_u = 1e-10 * c.scale
        for _ in range(60):
            if hi is not None and hi - lo <= tol_u:
                break
            delta = 1e-4 * width if hi is None else min(1e-4 * width, (hi - lo) / 4)
            probe = self.dual_at(state, k, lo + delta)
            if probe <= lam_tol:
                hi = lo + delta
                if delta <= tol_u * 10:
                    break
                cand = lo + delta / 2
            else:
                slope = (probe - llo) / delta
                if slope < -1e-14 * (1.0 + llo) / width:
                    cand = lo + llo / -slope
                else:
                    cand = lo + 2 * width if hi is None else (lo + hi) / 2
                if hi is not None and cand >= hi:
                    cand = (lo + hi) / 2
                lo, llo = lo + delta, probe
            lam_c = self.dual_at(state, k, cand)
            if lam_c > lam_tol:
                lo, llo = cand, lam_c
                width = max(width, cand - u0)
                continue
            hi = cand
            eps = max(1e-9 * (cand - u0), tol_u)
            if self.dual_at(state, k, cand - eps) > lam_tol:
                return cand, eps
            mid = (lo + hi) / 2
            lam_m = self.dual_at(state, k, mid)
            if lam_m > lam_tol:
                lo, llo = mid, lam_m
            else:
                hi = mid
            if hi - lo <= tol_u:
                break
        assert hi is not None
        return hi, hi - lo


def confidence(u_upper: float, u: float, r: float) -> float:
    """sigma_c = (u_upper - u) / (u_upper + r), clipped to [0, 1] (0 when degenerate)."""
    span = u_upper + r
    if span <= 0:
        return 0.0
    return min(max((u_upper - u) / span, 0.0), 1.0)
