"""Reproductions at given perturbations: the two obstacle phases, u_upper and confidence.

Phase 1 solves with every obstacle constraint at its free-ball radius D_j and finds the
critical set; phase 2 holds the critical nodes to (1 - sigma_s) D_j (docs/engine.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import CRITICAL_REL, Compiled, Solution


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
    b = np.array([s.radius for s in c.specs], dtype=float)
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
        """Solve with every obstacle constraint at radius D; return it and the critical set."""
        key = b[self.c.point_specs].tobytes() if self.c.point_specs else b"-"
        hit = self._phase1.get(key)
        if hit is not None:
            return hit
        c = self.c
        start = self._last
        sol = c.solve_lazy(
            b,
            start.included if start else frozenset(),
            start.halfspaces if start else (),
            prune=c.problem.prune,
            segments=c.problem.segment_clearance,
            deadline=self.deadline,
        )
        critical: frozenset[int] = frozenset()
        if c.shapes:
            obstacle = [s for s in sol.included if c.specs[s].kind == "obstacle"]
            top = max((sol.duals[s][0] for s in obstacle), default=0.0)
            critical = frozenset(
                s for s in obstacle if sol.duals[s][0] > CRITICAL_REL * max(1.0, top)
            )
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
        if c.shapes and sigma > 0:
            b2 = b.copy()
            if c.problem.obstacle_scope == "all":
                targets = c.obstacle_specs.ravel()
            else:
                targets = np.fromiter(critical, dtype=np.int64, count=len(critical))
            if len(targets):
                b2[targets] = (1.0 - sigma) * b[targets]
                sol = c.solve_lazy(
                    b2,
                    sol1.included | critical,
                    sol1.halfspaces,
                    prune=c.problem.prune,
                    segments=c.problem.segment_clearance,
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

    def dual_at(self, k: int, u: float, base: np.ndarray, sigma: float) -> float:
        """Dual of point constraint k (position in point_specs) at perturbation u."""
        bp = base.copy()
        bp[k] = self.c.problem.constraints[k].radius + u
        state = self.reproduce(bp, sigma)
        return state.sol.duals[self.c.point_specs[k]][0]

    def u_upper(self, k: int, state: State) -> tuple[float, float]:
        """Smallest u at which point constraint k becomes inactive, and its tolerance.

        dual(u) is non-increasing and piecewise linear; from the last u with a positive dual,
        step to where its piece reaches zero, verify just below, bisect past kinks.
        """
        c = self.c
        con = c.problem.constraints[k]
        s = c.point_specs[k]
        r, u0 = con.radius, con.perturbation
        lam0 = state.sol.duals[s][0]
        base = state.b[c.point_specs].copy()
        sigma = state.sigma
        lam_tol = 1e-9 * (1.0 + lam0)
        if lam0 <= lam_tol:
            return u0, 0.0
        lo, llo = u0, lam0
        hi: float | None = None
        width = max(r + u0, 1e-3 * c.scale)
        tol_u = 1e-10 * c.scale
        for _ in range(60):
            delta = 1e-4 * width if hi is None else min(1e-4 * width, (hi - lo) / 4)
            probe = self.dual_at(k, lo + delta, base, sigma)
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
            lam_c = self.dual_at(k, cand, base, sigma)
            if lam_c > lam_tol:
                lo, llo = cand, lam_c
                width = max(width, cand - u0)
                continue
            hi = cand
            eps = max(1e-9 * (cand - u0), tol_u)
            if self.dual_at(k, cand - eps, base, sigma) > lam_tol:
                return cand, eps
            mid = (lo + hi) / 2
            lam_m = self.dual_at(k, mid, base, sigma)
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
    return float(np.clip((u_upper - u) / span, 0.0, 1.0))
