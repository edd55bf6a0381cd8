"""Independent reference of docs/engine.md: cvxpy + Clarabel at tight tolerances.

Built straight from a `Problem` model, sharing no code with the engine. Dense and
simple on purpose: a checker for small problems (N <= 60 or so), not fast code.

What it computes (docs/engine.md, section by section):

- time association and anchors;
- the objective and its three energies (evaluated in numpy at the solution);
- point constraints (`l1`, `linf`, `dims`) and obstacle constraints (box, sphere,
  L1 distance from the anchor, `obstacle_dims`), the critical set and the
  obstacle confidence (`critical` and `all` scopes);
- every multiplier: for a constraint with `radius + u > 0` the multiplier of its one
  inequality (the row `sum t <= r + u` of the L1 form; the sum of the row multipliers
  of the `linf` box form); for a pinned one (`radius + u = 0`) the constraint is
  posed as the equalities `x_jd = y_d` and the smallest valid multiplier is
  `max_d |nu_d|` (l1) or `sum_d |nu_d|` (linf);
- segment clearance of a polyline, with its own segment-to-box and segment-to-sphere
  distances (signed distance along the segment, minimised exactly or by a convex
  line search).

Also the loaders of the paper's reference experiments (`reference/`, found by
`springline.engine.examples.find_reference_dir`: the only engine import here).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cvxpy as cp
import numpy as np
from hypothesis import assume
from hypothesis import strategies as st

from springline.engine.examples import find_reference_dir
from springline.schemas import (
    BoxObstacle,
    Demonstration,
    PointConstraint,
    Problem,
    SphereObstacle,
)

REFERENCE_DIR = find_reference_dir() or Path("../shared/data/reference")
"""The paper's reference answers ($SPRINGLINE_DATA/reference, else ../shared/data/reference):
never in the repository, so the checks against them skip, saying so, when it is absent."""

CLARABEL_TIGHT = {
    "tol_gap_abs": 1e-12,
    "tol_gap_rel": 1e-12,
    "tol_feas": 1e-12,
    "tol_ktratio": 1e-10,
    "max_iter": 1000,
}


# --------------------------------------------------------------------------- association


def sample_positions(demo: Demonstration) -> np.ndarray:
    """s_j in [0, 1] of every sample: j/(M-1), or normalised times."""
    m = len(demo.points)
    if demo.times is None:
        return np.arange(m, dtype=float) / (m - 1)
    t = np.asarray(demo.times, dtype=float)
    return (t - t[0]) / (t[-1] - t[0])


def time_association(demo: Demonstration, n: int) -> np.ndarray:
    """Node of every sample: floor(s_j (N - 1) + 0.5)."""
    s = sample_positions(demo)
    return np.floor(s * (n - 1) + 0.5).astype(int)


def anchors(problem: Problem) -> np.ndarray:
    """a_i: weighted mean of the demonstrations interpolated at s = i/(N-1)."""
    n, d = problem.n_nodes, problem.dim
    s_nodes = np.arange(n, dtype=float) / (n - 1)
    total = np.zeros((n, d))
    wsum = 0.0
    for demo in problem.demonstrations:
        s = sample_positions(demo)
        pts = np.asarray(demo.points, dtype=float)
        interp = np.column_stack([np.interp(s_nodes, s, pts[:, k]) for k in range(d)])
        total += demo.weight * interp
        wsum += demo.weight
    return total / wsum


def gamma(problem: Problem) -> float:
    if not problem.normalize:
        return 1.0
    return 1.0 / sum(demo.weight * len(demo.points) for demo in problem.demonstrations)


def difference_matrices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """First (N-1 x N) and second (N-2 x N) difference matrices, dense."""
    d1 = np.zeros((n - 1, n))
    for i in range(n - 1):
        d1[i, i], d1[i, i + 1] = -1.0, 1.0
    d2 = np.zeros((n - 2, n))
    for i in range(n - 2):
        d2[i, i], d2[i, i + 1], d2[i, i + 2] = 1.0, -2.0, 1.0
    return d1, d2


def energies(problem: Problem, x: np.ndarray) -> dict[str, float]:
    """The three terms of f0 at x (N x d), evaluated directly from the definition."""
    x = np.asarray(x, dtype=float)
    n = problem.n_nodes
    g = gamma(problem)
    approx = 0.0
    for demo in problem.demonstrations:
        nodes = time_association(demo, n)
        pts = np.asarray(demo.points, dtype=float)
        approx += demo.weight * float(np.sum((pts - x[nodes]) ** 2))
    stretch = float(np.sum(np.diff(x, axis=0) ** 2))
    bend = float(np.sum((x[:-2] - 2 * x[1:-1] + x[2:]) ** 2))
    return {
        "approximation": g * approx,
        "stretching": problem.stretch * stretch,
        "bending": problem.bend * bend,
    }


def objective(problem: Problem, x: np.ndarray) -> float:
    return float(sum(energies(problem, x).values()))


def gradient(problem: Problem, x: np.ndarray) -> np.ndarray:
    """grad f0 at x (N x d), from the definition."""
    x = np.asarray(x, dtype=float)
    n = problem.n_nodes
    g = gamma(problem)
    grad = np.zeros_like(x)
    for demo in problem.demonstrations:
        nodes = time_association(demo, n)
        pts = np.asarray(demo.points, dtype=float)
        np.add.at(grad, nodes, 2 * g * demo.weight * (x[nodes] - pts))
    d1, d2 = difference_matrices(n)
    grad += 2 * problem.stretch * d1.T @ (d1 @ x)
    grad += 2 * problem.bend * d2.T @ (d2 @ x)
    return grad


# --------------------------------------------------------------------------- geometry


def box_l1_distance(lo: np.ndarray, hi: np.ndarray, p: np.ndarray) -> float:
    return float(np.sum(np.maximum(0.0, np.maximum(lo - p, p - hi))))


def sphere_l1_distance(c: np.ndarray, radius: float, p: np.ndarray) -> float:
    """min ||p - q||_1 over the Euclidean ball ||q - c|| <= radius.

    KKT: the nearest point is c + clip(v, -t, t) with v = p - c and t chosen so that
    ||clip(v, -t, t)||_2 = radius; the distance is sum max(|v_d| - t, 0).
    """
    v = np.abs(np.asarray(p, dtype=float) - c)
    if float(np.linalg.norm(v)) <= radius:
        return 0.0
    lo, hi = 0.0, float(v.max())
    for _ in range(200):
        t = 0.5 * (lo + hi)
        if float(np.linalg.norm(np.minimum(v, t))) < radius:
            lo = t
        else:
            hi = t
    t = 0.5 * (lo + hi)
    return float(np.sum(np.maximum(v - t, 0.0)))


def obstacle_l1_distance(o: BoxObstacle | SphereObstacle, p: np.ndarray, dims: list[int]) -> float:
    p = np.asarray(p, dtype=float)[dims]
    if isinstance(o, BoxObstacle):
        return box_l1_distance(np.asarray(o.min)[dims], np.asarray(o.max)[dims], p)
    return sphere_l1_distance(np.asarray(o.center)[dims], o.radius, p)


def signed_distance(o: BoxObstacle | SphereObstacle, p: np.ndarray, dims: list[int]) -> float:
    """Euclidean signed distance over `dims` (negative inside), a convex function of p."""
    p = np.asarray(p, dtype=float)[dims]
    if isinstance(o, SphereObstacle):
        return float(np.linalg.norm(p - np.asarray(o.center)[dims]) - o.radius)
    lo, hi = np.asarray(o.min)[dims], np.asarray(o.max)[dims]
    q = np.abs(p - 0.5 * (lo + hi)) - 0.5 * (hi - lo)
    return float(np.linalg.norm(np.maximum(q, 0.0)) + min(float(q.max()), 0.0))


def segment_signed_distance(
    o: BoxObstacle | SphereObstacle, p: np.ndarray, q: np.ndarray, dims: list[int]
) -> float:
    """min over the segment [p, q] of the signed distance to o (negative: it enters o)."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    if isinstance(o, SphereObstacle):
        c = np.asarray(o.center, dtype=float)[dims]
        a, b = p[dims], q[dims]
        ab = b - a
        den = float(ab @ ab)
        t = 0.0 if den == 0.0 else min(1.0, max(0.0, float((c - a) @ ab) / den))
        return float(np.linalg.norm(a + t * ab - c) - o.radius)

    def f(t: float) -> float:
        return signed_distance(o, p + t * (q - p), dims)

    # The signed distance of a convex set is convex: golden-section search is exact
    # up to its tolerance; the ends are checked as well.
    lo, hi = 0.0, 1.0
    phi = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - phi * (hi - lo), lo + phi * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(120):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - phi * (hi - lo)
            f1 = f(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + phi * (hi - lo)
            f2 = f(x2)
    return min(f(0.0), f(1.0), f1, f2, f(0.5 * (lo + hi)))


def polyline_signed_clearance(problem: Problem, x: np.ndarray) -> float:
    """Least signed distance from the polyline x_0..x_{N-1} to any obstacle (inf if none)."""
    x = np.asarray(x, dtype=float)
    dims = problem.obstacle_dim_list
    best = math.inf
    for o in problem.obstacles:
        for i in range(len(x) - 1):
            best = min(best, segment_signed_distance(o, x[i], x[i + 1], dims))
    return best


def polyline_clearance(problem: Problem, x: np.ndarray) -> float | None:
    """docs/engine.md `clearance`: never negative, 0 when touching or crossing."""
    if not problem.obstacles:
        return None
    return max(0.0, polyline_signed_clearance(problem, x))


# --------------------------------------------------------------------------- the QP


class RefInfeasible(Exception):
    """The reference found the problem infeasible."""


@dataclass
class RefConstraint:
    """One constraint of the reference problem, in the engine's terms."""

    id: str
    kind: str  # "point" | "obstacle"
    node: int
    dims: list[int]
    center: np.ndarray  # d entries
    norm: str  # "l1" | "linf"
    radius: float
    perturbation: float
    obstacle: str | None = None
    critical: bool | None = None
    # results
    dual: float = 0.0
    dual_unique: bool = True
    value: float = 0.0
    active: bool = False

    @property
    def pinned(self) -> bool:
        return self.radius + self.perturbation <= 0.0

    def norm_value(self, x: np.ndarray) -> float:
        v = np.asarray(x[self.node], dtype=float)[self.dims] - self.center[self.dims]
        return float(np.sum(np.abs(v)) if self.norm == "l1" else np.max(np.abs(v)))


@dataclass
class RefResult:
    x: np.ndarray
    objective: float
    energies: dict[str, float]
    constraints: list[RefConstraint]
    critical: list[str] = field(default_factory=list)
    status: str = ""
    anchors: np.ndarray | None = None

    def by_id(self) -> dict[str, RefConstraint]:
        return {c.id: c for c in self.constraints}


def point_constraints(problem: Problem, perturbations: dict[str, float] | None = None):
    d = problem.dim
    out = []
    for c in problem.constraints:
        u = c.perturbation if perturbations is None else perturbations.get(c.id, c.perturbation)
        out.append(
            RefConstraint(
                id=c.id,
                kind="point",
                node=c.node % problem.n_nodes,
                dims=list(c.dims) if c.dims is not None else list(range(d)),
                center=np.asarray(c.center, dtype=float),
                norm=c.norm,
                radius=float(c.radius),
                perturbation=float(u),
            )
        )
    return out


def obstacle_radii(problem: Problem) -> dict[str, np.ndarray]:
    """D_j for every obstacle and node (L1 distance from the anchor over obstacle dims)."""
    a = anchors(problem)
    dims = problem.obstacle_dim_list
    return {
        o.id: np.array([obstacle_l1_distance(o, a[j], dims) for j in range(len(a))])
        for o in problem.obstacles
    }


def obstacle_constraints(
    problem: Problem, us: dict[str, np.ndarray] | None = None
) -> list[RefConstraint]:
    a = anchors(problem)
    dims = problem.obstacle_dim_list
    radii = obstacle_radii(problem)
    out = []
    for o in problem.obstacles:
        for j in range(problem.n_nodes):
            u = 0.0 if us is None else float(us[o.id][j])
            out.append(
                RefConstraint(
                    id=f"obstacle:{o.id}:{j}",
                    kind="obstacle",
                    node=j,
                    dims=dims,
                    center=a[j].copy(),
                    norm="l1",
                    radius=float(radii[o.id][j]),
                    perturbation=u,
                    obstacle=o.id,
                )
            )
    return out


def solve_constraints(problem: Problem, constraints: list[RefConstraint]) -> RefResult:
    """Solve min f0 subject to `constraints` with Clarabel; fill in every multiplier."""
    if problem.association != "time":
        raise NotImplementedError("the reference implements time association only")
    n, d = problem.n_nodes, problem.dim
    a = anchors(problem)
    g = gamma(problem)
    d1, d2 = difference_matrices(n)

    z = cp.Variable((n, d))  # x = a + z: the large constant does not cancel in the solver
    x = a + z
    terms = []
    for demo in problem.demonstrations:
        nodes = time_association(demo, n)
        pts = np.asarray(demo.points, dtype=float)
        sel = np.zeros((len(nodes), n))
        sel[np.arange(len(nodes)), nodes] = 1.0
        terms.append(g * demo.weight * cp.sum_squares(sel @ z - (pts - sel @ a)))
    if problem.stretch > 0:
        terms.append(problem.stretch * cp.sum_squares(d1 @ z + d1 @ a))
    if problem.bend > 0:
        terms.append(problem.bend * cp.sum_squares(d2 @ z + d2 @ a))

    cons = []
    handles: list[tuple[RefConstraint, str, list]] = []
    # Group the (many, identical in form) obstacle rows of one obstacle into vector rows.
    groups: dict[str, list[RefConstraint]] = {}
    for c in constraints:
        rhs = c.radius + c.perturbation
        if c.pinned:
            eq = x[c.node, c.dims] == c.center[c.dims]
            cons.append(eq)
            handles.append((c, "pinned", [eq]))
        elif c.kind == "obstacle":
            groups.setdefault(c.obstacle or "", []).append(c)
        elif c.norm == "l1":
            t = cp.Variable(len(c.dims))
            diff = x[c.node, c.dims] - c.center[c.dims]
            row = cp.sum(t) <= rhs
            cons += [diff <= t, -diff <= t, row]
            handles.append((c, "l1", [row]))
        else:
            diff = x[c.node, c.dims] - c.center[c.dims]
            up, down = diff <= rhs, -diff <= rhs
            cons += [up, down]
            handles.append((c, "linf", [up, down]))
    for group in groups.values():
        nodes = [c.node for c in group]
        dims = group[0].dims
        centers = np.array([c.center[dims] for c in group])
        rhs = np.array([c.radius + c.perturbation for c in group])
        t = cp.Variable((len(group), len(dims)))
        diff = x[nodes][:, dims] - centers
        row = cp.sum(t, axis=1) <= rhs
        cons += [diff <= t, -diff <= t, row]
        handles.append((None, "group", [row, group]))  # type: ignore[arg-type]

    prob = cp.Problem(cp.Minimize(cp.sum(terms)), cons)
    prob.solve(solver=cp.CLARABEL, **CLARABEL_TIGHT)
    if prob.status in ("infeasible", "infeasible_inaccurate"):
        raise RefInfeasible(prob.status)
    if prob.status not in ("optimal", "optimal_inaccurate"):
        raise RuntimeError(f"reference solve failed: {prob.status}")
    xs = np.asarray(x.value, dtype=float)

    for c, how, objs in handles:
        if how == "group":
            row, group = objs
            duals = np.maximum(np.asarray(row.dual_value, dtype=float).ravel(), 0.0)
            for cc, lam in zip(group, duals, strict=True):
                cc.dual, cc.dual_unique = float(lam), True
            continue
        if how == "pinned":
            nu = np.abs(np.asarray(objs[0].dual_value, dtype=float).ravel())
            c.dual = float(nu.max() if c.norm == "l1" else nu.sum())
            c.dual_unique = False
        elif how == "l1":
            c.dual, c.dual_unique = float(max(objs[0].dual_value, 0.0)), True
        else:
            lam = sum(float(np.sum(np.maximum(o.dual_value, 0.0))) for o in objs)
            c.dual, c.dual_unique = lam, True
    polished = polish(problem, constraints, xs)
    if polished is not None:
        xs = polished
    scale = 1.0 + float(np.max(np.abs(xs)))
    for c in constraints:
        c.value = c.norm_value(xs) - c.radius
        c.active = c.value >= c.perturbation - 1e-7 * scale
    en = energies(problem, xs)
    return RefResult(
        x=xs,
        objective=float(sum(en.values())),
        energies=en,
        constraints=constraints,
        status=prob.status + ("+polished" if polished is not None else ""),
        anchors=a,
    )


def hessian_and_linear(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """f0(x) = 1/2 x^T H x + q^T x + const, x flattened row-major (index i*d + k)."""
    n, d = problem.n_nodes, problem.dim
    g = gamma(problem)
    d1, d2 = difference_matrices(n)
    hn = 2 * problem.stretch * d1.T @ d1 + 2 * problem.bend * d2.T @ d2
    q = np.zeros((n, d))
    for demo in problem.demonstrations:
        nodes = time_association(demo, n)
        pts = np.asarray(demo.points, dtype=float)
        np.add.at(hn, (nodes, nodes), 2 * g * demo.weight)
        np.add.at(q, nodes, -2 * g * demo.weight * pts)
    return np.kron(hn, np.eye(d)), q.ravel()


def polish(problem: Problem, constraints: list[RefConstraint], x: np.ndarray) -> np.ndarray | None:
    """Recompute x and the multipliers exactly from the active set of the interior point.

    The interior-point multipliers are accurate to a few 1e-7 relative at best on badly
    scaled problems; the equality-constrained QP of the identified active set (pinned
    coordinates, L1 vertices, active faces) is solved by one dense KKT solve. A few
    primal-dual active-set corrections follow (add a violated constraint, drop one with a
    negative multiplier). The answer is kept only when it is feasible, its multipliers
    are valid and its objective is no worse than the interior point's.
    Returns the polished x (the constraints' duals are updated in place) or None.
    """
    scale = 1.0 + float(np.max(np.abs(x)))
    dmax = max([c.dual for c in constraints], default=0.0)
    act_thr = 1e-7 * max(1.0, dmax)
    active = {i for i, c in enumerate(constraints) if c.pinned or c.dual > act_thr}
    h, q = hessian_and_linear(problem)
    ref_x = x
    for _ in range(12):
        out = _active_set_solve(problem, constraints, active, ref_x, scale, h, q)
        if out is None:
            return None
        xp, duals, violated, negative = out
        if not violated and not negative:
            break
        active = (active | violated) - negative
    else:
        return None
    if objective(problem, xp) > objective(problem, x) * (1 + 1e-10) + 1e-12:
        return None
    for i, c in enumerate(constraints):
        c.dual, c.dual_unique = duals[i]
    return xp


def _active_set_solve(problem, constraints, active, x, scale, h, q):
    """One equality-constrained solve; returns (x, duals, violated, negative) or None."""
    n, d = problem.n_nodes, problem.dim
    dmax = max([c.dual for c in constraints], default=0.0)
    vtx_tol = 1e-8 * scale
    rows: list[np.ndarray] = []
    rhs: list[float] = []
    plan: list[tuple[int, RefConstraint, list[tuple[int, str]]]] = []

    def add(coeffs: dict[int, float], b: float) -> int:
        row = np.zeros(n * d)
        for k, v in coeffs.items():
            row[k] += v
        rows.append(row)
        rhs.append(b)
        return len(rows) - 1

    for i, c in enumerate(constraints):
        j = c.node
        entries: list[tuple[int, str]] = []
        if c.pinned:
            for k in c.dims:
                entries.append((add({j * d + k: 1.0}, float(c.center[k])), "nu"))
        elif i in active:
            v = x[j, c.dims] - c.center[c.dims]
            b = c.radius + c.perturbation
            if c.norm == "l1":
                face: dict[int, float] = {}
                off = 0.0
                for k, vk in zip(c.dims, v, strict=True):
                    if abs(vk) <= vtx_tol:
                        entries.append((add({j * d + k: 1.0}, float(c.center[k])), "vertex"))
                    else:
                        s = 1.0 if vk > 0 else -1.0
                        face[j * d + k] = s
                        off += s * float(c.center[k])
                if not face:
                    return None
                entries.append((add(face, b + off), "lambda"))
            else:
                vmax = float(np.max(np.abs(v)))
                for k, vk in zip(c.dims, v, strict=True):
                    if abs(vk) >= vmax - vtx_tol:
                        s = 1.0 if vk > 0 else -1.0
                        entries.append((add({j * d + k: s}, b + s * float(c.center[k])), "mu"))
        plan.append((i, c, entries))

    m = len(rows)
    if m:
        e = np.array(rows)
        if np.linalg.matrix_rank(e) < m:
            return None  # dependent rows: the multipliers are not unique
        kkt_m = np.block([[h, e.T], [e, np.zeros((m, m))]])
        sol = np.linalg.solve(kkt_m, np.concatenate([-q, np.array(rhs)]))
    else:
        sol = np.linalg.solve(h, -q)
    xp = sol[: n * d].reshape(n, d)
    mult = sol[n * d :]
    ftol = 1e-9 * scale
    mtol = 1e-9 * max(1.0, dmax)
    duals: dict[int, tuple[float, bool]] = {}
    violated: set[int] = set()
    negative: set[int] = set()
    for i, c, entries in plan:
        if c.norm_value(xp) - c.radius > c.perturbation + ftol:
            if entries:
                return None  # an equality row that does not hold: wrong sign pattern
            violated.add(i)
        if c.pinned:
            nu = np.abs([mult[r] for r, _ in entries])
            duals[i] = (float(nu.max() if c.norm == "l1" else nu.sum()), False)
        elif entries:
            if c.norm == "l1":
                lam = float(next(mult[r] for r, role in entries if role == "lambda"))
                nus = [abs(mult[r]) for r, role in entries if role == "vertex"]
                if any(nu > lam + mtol for nu in nus):
                    return None
            else:
                mus = [mult[r] for r, _ in entries]
                lam = float(sum(mus))
                if min(mus) < -mtol:
                    negative.add(i)
            if lam < -mtol:
                negative.add(i)
            duals[i] = (max(lam, 0.0), True)
        else:
            duals[i] = (0.0, True)
    return xp, duals, violated, negative


def critical_threshold(duals: list[float]) -> float:
    return 1e-6 * max(1.0, max(duals, default=0.0))


def solve(
    problem: Problem,
    *,
    perturbations: dict[str, float] | None = None,
    obstacle_confidence: float | None = None,
    critical: set[str] | None = None,
) -> RefResult:
    """The reference answer to `problem` (docs/engine.md), every constraint present.

    `perturbations` overrides point-constraint perturbations by id (for sweeps);
    `obstacle_confidence` overrides sigma_s (for families); `critical` fixes the critical
    set instead of computing it (a sweep keeps the critical set of its base problem:
    only the swept constraint's bound moves, so p*(u) is the perturbation function).
    """
    if problem.segment_clearance and problem.obstacles:
        raise NotImplementedError("the reference solves segment_clearance = false only")
    sigma = problem.obstacle_confidence if obstacle_confidence is None else obstacle_confidence
    points = point_constraints(problem, perturbations)
    if not problem.obstacles:
        return solve_constraints(problem, points)
    base = None
    if critical is None or sigma == 0.0:
        # Critical set: every obstacle constraint at u = 0.
        base = solve_constraints(problem, points + obstacle_constraints(problem))
    if critical is None:
        obs = [c for c in base.constraints if c.kind == "obstacle"]
        thr = critical_threshold([c.dual for c in obs])
        critical = {c.id for c in obs if c.dual > thr}
    radii = obstacle_radii(problem)
    us = {}
    for o in problem.obstacles:
        u = np.zeros(problem.n_nodes)
        for j in range(problem.n_nodes):
            cid = f"obstacle:{o.id}:{j}"
            if problem.obstacle_scope == "all" or cid in critical:
                u[j] = -sigma * radii[o.id][j]
        us[o.id] = u
    if sigma == 0.0:
        result = base
    else:
        result = solve_constraints(
            problem, point_constraints(problem, perturbations) + obstacle_constraints(problem, us)
        )
    for c in result.constraints:
        if c.kind == "obstacle":
            c.critical = c.id in critical
    result.critical = sorted(critical)
    return result


# --------------------------------------------------------------------------- confidence


def confidence(u_upper: float, u: float, r: float) -> float:
    if u_upper + r <= 0.0:
        return 0.0
    return float(min(1.0, max(0.0, (u_upper - u) / (u_upper + r))))


def dual_at(
    problem: Problem, cid: str, u: float, critical: set[str] | None = None
) -> tuple[float, float]:
    """(p*(u), dual(u)) of point constraint `cid` with its perturbation set to u.

    The critical set is the base problem's unless given (see `solve`).
    """
    if critical is None and problem.obstacles:
        critical = set(solve(problem).critical)
    res = solve(problem, perturbations={cid: u}, critical=critical)
    return res.objective, res.by_id()[cid].dual


# --------------------------------------------------------------------------- paper data


def absent(name: str) -> str:
    """Why a check against the paper's reference answers skips (they stay out of the repo)."""
    return (
        f"the paper's reference answers are not in the repository and {REFERENCE_DIR / name} "
        "is absent: put ../shared/data beside the checkout (or set SPRINGLINE_DATA to it)"
    )


def load_reference(name: str) -> dict[str, Any] | None:
    path = REFERENCE_DIR / name
    if not path.exists():
        return None
    return json.loads(path.read_text())


def problem_from_reference(p: dict[str, Any], **overrides: Any) -> Problem:
    """A Problem reproducing one reference problem exactly (authors' un-normalised objective).

    Every reference constraint becomes a point constraint (node, dims, centre given on
    dims with the other entries filled with the demonstration value, radius r,
    perturbation u).
    """
    demo = [list(map(float, row)) for row in p["demo"]]
    cons = []
    for c in p["constraints"]:
        center = list(demo[c["node"]])
        for k, dim in enumerate(c["dims"]):
            center[dim] = float(c["y"][k])
        cons.append(
            PointConstraint(
                id=c["name"],
                node=c["node"],
                center=center,
                radius=float(c["r"]),
                dims=list(c["dims"]),
                norm="l1",
                perturbation=float(c["u"]),
            )
        )
    kwargs: dict[str, Any] = {
        "demonstrations": [Demonstration(points=demo)],
        "nodes": p["n_pts"],
        "stretch": p["alpha"],
        "bend": p["beta"],
        "normalize": False,
        "constraints": cons,
        "segment_clearance": False,
        "confidence": False,
    }
    kwargs.update(overrides)
    return Problem(**kwargs)


def box_obstacle_problem(ref: dict[str, Any], sigma: float, **overrides: Any) -> Problem:
    """The paper's obstacle experiment built the engine's way: endpoints + a box obstacle."""
    full = next(p for p in ref["problems"] if p["id"] == "obstacle_full")
    points = [c for c in full["constraints"] if not c["name"].startswith("obs_")]
    x0, y0, x1, y1 = ref["box"]
    base = problem_from_reference({**full, "constraints": points})
    kwargs: dict[str, Any] = {
        "obstacles": [BoxObstacle(id="box", min=[x0, y0], max=[x1, y1])],
        "obstacle_dims": [0, 1],
        "obstacle_confidence": sigma,
    }
    kwargs.update(overrides)
    return Problem(**{**base.model_dump(), **kwargs})


# --------------------------------------------------------------------------- KKT check


@dataclass
class Kkt:
    stationarity: float  # min over subgradients of max |grad f0 + sum lambda s|, scaled
    primal: float  # largest violation value - u (>= 0), absolute
    complementarity: float  # largest |lambda (value - u)|, scaled
    dual_sign: float  # most negative dual (as a positive number)
    scale: float  # the gradient scale used


def kkt(
    problem: Problem,
    x: np.ndarray,
    items: list[tuple[RefConstraint, float]],
    *,
    vertex_tol: float = 1e-7,
) -> Kkt:
    """KKT residuals of (x, duals) from first principles.

    `items` pairs each constraint (its node, dims, centre, norm, radius, perturbation) with
    the dual claimed for it. Stationarity asks for a subgradient s_c of every constraint
    at x such that grad f0(x) + sum_c lambda_c s_c = 0; it is found by a small LP over the
    subdifferentials (sign where a coordinate is off the vertex, free in [-1, 1] where it
    is on it, for l1; the active face simplex, or the l1 ball where pinned, for linf).
    """
    from scipy.optimize import linprog

    x = np.asarray(x, dtype=float)
    n, d = x.shape
    g = gradient(problem, x).ravel()
    lam_max = max([lam for _, lam in items], default=0.0)
    scale = max(1.0, float(np.max(np.abs(g))), lam_max)
    xscale = 1.0 + float(np.max(np.abs(x)))
    vtol = vertex_tol * xscale
    fixed = g.copy()
    # Free variables: (coordinate index, coefficient) columns with bounds; groups with sums.
    cols: list[tuple[int, float]] = []  # (flat coordinate, sign of its contribution)
    bounds: list[tuple[float, float]] = []
    eq_groups: list[tuple[list[int], float]] = []  # sum of these columns == value
    le_groups: list[tuple[list[int], float]] = []  # sum of these columns <= value
    primal = 0.0
    compl = 0.0
    neg = 0.0
    for c, lam in items:
        slack = c.perturbation - (c.norm_value(x) - c.radius)
        primal = max(primal, -slack)
        compl = max(compl, abs(lam * slack) / scale)
        neg = max(neg, -lam)
        if lam <= 0.0:
            continue
        v = x[c.node, c.dims] - c.center[c.dims]
        flat = [c.node * d + k for k in c.dims]
        if c.norm == "l1":
            for f, vk in zip(flat, v, strict=True):
                if abs(vk) > vtol:
                    fixed[f] += lam * (1.0 if vk > 0 else -1.0)
                else:
                    cols.append((f, 1.0))
                    bounds.append((-lam, lam))
        else:
            vmax = float(np.max(np.abs(v)))
            if vmax <= vtol:  # pinned: any nu with ||nu||_1 <= lam (split in +/- parts)
                group = []
                for f in flat:
                    for sgn in (1.0, -1.0):
                        cols.append((f, sgn))
                        bounds.append((0.0, None))
                        group.append(len(cols) - 1)
                le_groups.append((group, lam))
            else:
                group = []
                for f, vk in zip(flat, v, strict=True):
                    if abs(vk) >= vmax - vtol:
                        cols.append((f, 1.0 if vk > 0 else -1.0))
                        bounds.append((0.0, None))
                        group.append(len(cols) - 1)
                eq_groups.append((group, lam))
    if not cols:
        stat = float(np.max(np.abs(fixed))) / scale
        return Kkt(stat, primal, compl, neg, scale)
    # LP: minimise t s.t. -t <= fixed + M y <= t, y in bounds and groups.
    m = len(cols)
    nvar = m + 1
    rows_ub, b_ub = [], []
    touched = sorted({f for f, _ in cols})
    untouched = np.ones(n * d, dtype=bool)
    untouched[touched] = False
    base = float(np.max(np.abs(fixed[untouched]))) if untouched.any() else 0.0
    for f in touched:
        row = np.zeros(nvar)
        for i, (ff, sgn) in enumerate(cols):
            if ff == f:
                row[i] = sgn
        plus = row.copy()
        plus[-1] = -1.0
        rows_ub.append(plus)
        b_ub.append(-fixed[f])
        minus = -row
        minus[-1] = -1.0
        rows_ub.append(minus)
        b_ub.append(fixed[f])
    for group, val in le_groups:
        row = np.zeros(nvar)
        row[group] = 1.0
        rows_ub.append(row)
        b_ub.append(val)
    a_eq, b_eq = [], []
    for group, val in eq_groups:
        row = np.zeros(nvar)
        row[group] = 1.0
        a_eq.append(row)
        b_eq.append(val)
    cost = np.zeros(nvar)
    cost[-1] = 1.0
    res = linprog(
        cost,
        A_ub=np.array(rows_ub),
        b_ub=np.array(b_ub),
        A_eq=np.array(a_eq) if a_eq else None,
        b_eq=np.array(b_eq) if b_eq else None,
        bounds=[*bounds, (0.0, None)],
        method="highs",
    )
    if res.status != 0:
        return Kkt(math.inf, primal, compl, neg, scale)
    stat = max(base, float(res.x[-1])) / scale
    return Kkt(stat, primal, compl, neg, scale)


# --------------------------------------------------------------------------- comparisons


def dual_tol(a: float, b: float, scale: float, rtol: float = 1e-6, floor: float = 1e-8) -> float:
    """Allowed |a - b|: rtol relative plus an absolute floor of `floor` max(1, scale)."""
    return rtol * max(abs(a), abs(b)) + floor * max(1.0, scale)


def compare(
    problem: Problem,
    rep: Any,
    res: RefResult,
    *,
    obj_rtol: float = 1e-8,
    x_tol: float = 1e-6,
    dual_rtol: float = 1e-6,
) -> list[str]:
    """Every disagreement between an engine Reproduction and the reference answer."""
    out: list[str] = []
    x = np.asarray(rep.reproduction, dtype=float)
    if x.shape != res.x.shape:
        return [f"reproduction shape {x.shape} != {res.x.shape}"]
    if abs(rep.objective - res.objective) > obj_rtol * max(1.0, abs(res.objective)):
        out.append(f"objective {rep.objective!r} != reference {res.objective!r}")
    e = rep.energies
    for key, val in (
        ("approximation", e.approximation),
        ("stretching", e.stretching),
        ("bending", e.bending),
    ):
        if abs(val - res.energies[key]) > obj_rtol * max(1.0, abs(res.objective)):
            out.append(f"energy {key} {val!r} != reference {res.energies[key]!r}")
    xscale = 1.0 + float(np.max(np.abs(res.x)))
    dx = float(np.max(np.abs(x - res.x)))
    if dx > x_tol * xscale:
        out.append(f"reproduction differs by {dx:.3g} (scale {xscale:.3g})")
    scale = max([c.dual for c in res.constraints], default=0.0)
    engine = {c.id: c for c in rep.constraints}
    pruned = set(rep.pruned)
    for c in res.constraints:
        ec = engine.get(c.id)
        if ec is None:
            if c.kind == "point":
                out.append(f"{c.id}: point constraint missing from the result")
            elif c.id not in pruned:
                out.append(f"{c.id}: obstacle constraint neither listed nor pruned")
            elif c.dual > dual_tol(c.dual, 0.0, scale, dual_rtol):
                out.append(f"{c.id}: pruned but its reference dual is {c.dual!r}")
            continue
        if c.id in pruned:
            out.append(f"{c.id}: both listed and pruned")
        if ec.node != c.node:
            out.append(f"{c.id}: node {ec.node} != {c.node}")
        if abs(ec.radius - c.radius) > 1e-9 * (1 + abs(c.radius)):
            out.append(f"{c.id}: radius {ec.radius!r} != {c.radius!r}")
        if abs(ec.perturbation - c.perturbation) > 1e-9 * (1 + abs(c.radius)):
            out.append(f"{c.id}: perturbation {ec.perturbation!r} != {c.perturbation!r}")
        if ec.dual_unique != c.dual_unique:
            out.append(f"{c.id}: dual_unique {ec.dual_unique} != {c.dual_unique}")
        if abs(ec.dual - c.dual) > dual_tol(ec.dual, c.dual, scale, dual_rtol):
            what = "dual" if c.dual_unique else "dual (smallest multiplier)"
            out.append(f"{c.id}: {what} {ec.dual!r} != reference {c.dual!r}")
        if abs(ec.value - c.value) > x_tol * xscale:
            out.append(f"{c.id}: value {ec.value!r} != reference {c.value!r}")
        if c.dual > 1e-6 * max(1.0, scale) and not ec.active:
            out.append(f"{c.id}: inactive, but its reference dual is {c.dual!r}")
        if c.value < c.perturbation - 1e-5 * xscale and ec.active:
            out.append(f"{c.id}: active, but slack {c.perturbation - c.value!r} in the reference")
        if c.kind == "obstacle" and ec.critical is not None and ec.critical != c.critical:
            out.append(f"{c.id}: critical {ec.critical} != reference {c.critical}")
    if problem.obstacles and sorted(rep.critical) != sorted(res.critical):
        out.append(f"critical set {sorted(rep.critical)} != reference {sorted(res.critical)}")
    return out


def engine_kkt(problem: Problem, rep: Any, res: RefResult) -> Kkt:
    """KKT residuals of the engine's answer, with the reference's constraint geometry.

    Pruned constraints take dual 0 (they must still be satisfied).
    """
    engine = {c.id: c for c in rep.constraints}
    items = [(c, engine[c.id].dual if c.id in engine else 0.0) for c in res.constraints]
    return kkt(problem, np.asarray(rep.reproduction, dtype=float), items)


# --------------------------------------------------------------------------- random problems
# Hypothesis strategies shared by the agreement, sensitivity and segment tests.


def curve(rng: np.random.Generator, d: int, m: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, m)
    out = np.zeros((m, d))
    for k in range(d):
        out[:, k] = rng.normal() * 0.3 + rng.normal() * s
        for f in range(1, 4):
            out[:, k] += rng.normal() * 0.5 / f * np.sin(np.pi * f * s + rng.uniform(0, np.pi))
    return out


def clear_of(o, pts: np.ndarray, dims: list[int], margin: float) -> bool:
    return all(signed_distance(o, p, dims) > margin for p in pts)


def polyline_clear_of(o, pts: np.ndarray, dims: list[int], margin: float) -> bool:
    """No segment comes within `margin` of o (boxes: a slab test on the box grown by margin,
    a conservative and fast stand-in for the signed distance)."""
    pts = np.asarray(pts, dtype=float)
    if isinstance(o, SphereObstacle):
        return all(
            segment_signed_distance(o, pts[i], pts[i + 1], dims) > margin
            for i in range(len(pts) - 1)
        )
    lo = np.asarray(o.min, dtype=float)[dims] - margin
    hi = np.asarray(o.max, dtype=float)[dims] + margin
    for i in range(len(pts) - 1):
        p, q = pts[i][dims], pts[i + 1][dims]
        t0, t1 = 0.0, 1.0
        for k in range(len(dims)):
            dk = q[k] - p[k]
            if dk == 0.0:
                if not lo[k] <= p[k] <= hi[k]:
                    t0, t1 = 1.0, 0.0
                    break
                continue
            a, b = (lo[k] - p[k]) / dk, (hi[k] - p[k]) / dk
            t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t1 >= t0:
            return False
    return True


@st.composite
def problems(draw, *, with_obstacles: bool, norms: tuple[str, ...] = ("l1", "linf")) -> Problem:
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    d = draw(st.integers(1, 3))
    n = draw(st.integers(6, 36))
    k = draw(st.integers(1, 2))
    base_m = draw(st.integers(4, 30))
    base = curve(rng, d, 64)
    demos = []
    for i in range(k):
        m = base_m if i == 0 else draw(st.integers(4, 30))
        s64 = np.linspace(0.0, 1.0, 64)
        sm = np.linspace(0.0, 1.0, m)
        pts = np.column_stack([np.interp(sm, s64, base[:, j]) for j in range(d)])
        if i > 0:
            pts = pts + rng.normal(scale=0.05, size=pts.shape)
        times = None
        if draw(st.booleans()):
            times = np.cumsum(rng.uniform(0.5, 1.5, size=m)).tolist()
        weight = float(rng.uniform(0.5, 3.0)) if draw(st.booleans()) else 1.0
        demos.append(Demonstration(points=pts.tolist(), times=times, weight=weight))
    problem = Problem(demonstrations=demos, nodes=n, segment_clearance=False)
    anch = anchors(problem)
    samples = np.vstack([np.asarray(dm.points) for dm in demos])
    span = max(1e-3, float(np.max(np.ptp(samples, axis=0))))

    obstacles: list[BoxObstacle | SphereObstacle] = []
    odims = None
    if with_obstacles:
        if d == 3 and draw(st.booleans()):
            odims = [0, 1]
        dims = odims if odims is not None else list(range(d))
        for oi in range(draw(st.integers(1, 2))):
            shape = draw(st.sampled_from(["box", "sphere"]))
            for _ in range(30):
                i = int(rng.integers(1, n - 1))
                direction = rng.normal(size=d)
                direction[[j for j in range(d) if j not in dims]] = 0.0
                direction /= np.linalg.norm(direction) + 1e-12
                size = float(rng.uniform(0.08, 0.3)) * span
                gap = float(rng.uniform(0.01, 0.1)) * span
                center = anch[i] + (size + gap) * direction
                if shape == "box":
                    half = size * rng.uniform(0.5, 1.0, size=d)
                    o = BoxObstacle(
                        id=f"b{oi}", min=(center - half).tolist(), max=(center + half).tolist()
                    )
                else:
                    o = SphereObstacle(id=f"s{oi}", center=center.tolist(), radius=size)
                margin = 0.005 * span
                if (
                    clear_of(o, anch, dims, margin)
                    and polyline_clear_of(o, anch, dims, margin)
                    and all(
                        polyline_clear_of(o, np.asarray(dm.points), dims, margin) for dm in demos
                    )
                ):
                    obstacles.append(o)
                    break
        assume(obstacles)

    constraints = []
    n_cons = draw(st.integers(0 if with_obstacles else 1, 3))
    pool = [0, n - 1, *range(1, n - 1)]
    nodes = []
    for j in pool[:2] + list(rng.permutation(pool[2:])):
        if len(nodes) < n_cons and j not in nodes:
            nodes.append(int(j))
    for ci, j in enumerate(nodes):
        dims = list(range(d))
        if d > 1 and draw(st.booleans()):
            dims = sorted(rng.choice(d, size=int(rng.integers(1, d)), replace=False).tolist())
        norm = draw(st.sampled_from(list(norms)))
        kind = draw(st.sampled_from(["pinned", "ball", "ball", "pinned_by_u", "loose"]))
        offset = rng.normal(scale=0.15 * span, size=d)
        if obstacles:
            odl = problem.obstacle_dim_list if odims is None else odims
            dmin = min(obstacle_l1_distance(o, anch[j], odl) for o in obstacles)
            l1 = float(np.sum(np.abs(offset[odl])))
            if l1 > 0.25 * dmin:
                offset *= 0.25 * dmin / l1
        center = anch[j] + offset
        radius, u = 0.0, 0.0
        if kind == "ball":
            radius = float(rng.uniform(0.01, 0.1)) * span
            u = float(rng.uniform(-0.5, 0.5)) * radius
        elif kind == "pinned_by_u":
            radius = float(rng.uniform(0.01, 0.1)) * span
            u = -radius
        elif kind == "loose":
            radius = float(rng.uniform(0.2, 0.5)) * span
        node = j - n if draw(st.booleans()) and j == n - 1 else j
        constraints.append(
            PointConstraint(
                id=f"p{ci}",
                node=node,
                center=center.tolist(),
                radius=radius,
                dims=dims if draw(st.booleans()) or dims != list(range(d)) else None,
                norm=norm,
                perturbation=u,
            )
        )
    sigma = 0.0
    scope = "critical"
    if obstacles:
        scope = draw(st.sampled_from(["critical", "critical", "all"]))
        levels = [0.0, 0.4, 1.0] if scope == "critical" else [0.0, 0.3, 0.6]
        sigma = draw(st.sampled_from(levels))
    return Problem(
        demonstrations=demos,
        nodes=n,
        stretch=draw(st.sampled_from([0.05, 0.5, 1.0, 5.0, 20.0])),
        bend=draw(st.sampled_from([0.0, 0.5, 1.0, 10.0])),
        normalize=draw(st.booleans()),
        constraints=constraints,
        obstacles=obstacles,
        obstacle_dims=odims,
        obstacle_confidence=sigma,
        obstacle_scope=scope,
        prune=draw(st.booleans()),
        segment_clearance=False,
        confidence=draw(st.booleans()),
    )
