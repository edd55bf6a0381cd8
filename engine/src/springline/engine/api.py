"""Public engine verbs: solve, sensitivity, family (schema models in, schema models out)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from springline.schemas import (
    FamilyRequest,
    FamilyResult,
    Problem,
    Reproduction,
    SensitivityRequest,
    SensitivityResult,
    SensitivitySample,
)

from . import geometry, objective
from .assembly import (
    Demos,
    demos_of,
    elastic,
    energies,
    nearest_association,
    objectives,
)
from .conditioning import certified
from .model import Compiled
from .reproduce import Reproducer, State, confidence
from .scaling import Scaling

Progress = Callable[[int, int], None]
"""A progress callback: `(done, total)`, samples of a sweep or levels of a family, called
as they are done (from the calling thread; keep it cheap, it runs inside the sweep)."""


def compile_problem(
    problem: Problem, deadline: float | None = None, demos: Demos | None = None
) -> Reproducer:
    """Assemble the problem once; with `nearest` association, iterate it to a fixed point
    (`demos`: the problem's demonstrations as arrays, when made already)."""
    demos = demos_of(problem) if demos is None else demos
    obj = objective.for_time_association(problem, demos)
    rep = Reproducer(Compiled(problem, demos, obj), deadline)
    if problem.association == "nearest":
        node_of = obj.el.node_of
        for _ in range(problem.association_rounds):
            x = rep.reproduce().sol.x
            new = nearest_association(demos, x)
            if np.array_equal(new, node_of):
                break
            node_of = new
            obj = objective.build(problem, demos, elastic(problem, demos, node_of))
            rep = Reproducer(Compiled(problem, demos, obj), deadline)
    return rep


def _deadline(time_limit: float | None) -> float | None:
    return None if time_limit is None else time.perf_counter() + time_limit


def _tight(value: float, u: float, scale: float) -> bool:
    return value >= u - 1e-7 * max(scale, 1e-12)


def reproduction(rep: Reproducer, state: State, *, with_confidence: bool) -> Reproduction:
    """The Reproduction document for one state (u_upper per active point constraint)."""
    c = rep.c
    p = c.problem
    sol = state.sol
    x = sol.x
    en = energies(p, c.demos, c.el.node_of, x)
    results: list[dict] = []  # validated once with the whole document (cheaper than each)
    shaping: list[float] = []
    for k, (con, s) in enumerate(zip(p.constraints, c.point_specs, strict=True)):
        spec = c.specs[s]
        dual, unique = sol.duals[s]
        diff = x[spec.node, spec.dims] - np.asarray(con.center, float)[spec.dims]
        norm = np.abs(diff).sum() if con.norm == "l1" else np.abs(diff).max()
        value = float(norm - con.radius)
        active = _tight(value, con.perturbation, c.scale)
        extra: dict = {}
        if with_confidence:
            if active and dual > 0:
                uu, tol = rep.u_upper(k, state)
            else:
                uu, tol = con.perturbation, 0.0
            conf = confidence(uu, con.perturbation, con.radius) if dual > 0 else 0.0
            extra = {"u_upper": uu, "u_upper_tol": tol, "confidence": conf}
            if active and dual > 0:
                shaping.append(conf)
        results.append(
            {
                "id": con.id,
                "kind": "point",
                "node": spec.node,
                "dual": dual,
                "active": active,
                "value": value,
                "radius": con.radius,
                "perturbation": con.perturbation,
                "dual_unique": unique,
                **extra,
            }
        )
    pruned: list[str] = []
    critical_ids: list[str] = []
    duals = [np.asarray([r["dual"] for r in results], dtype=float)]
    if c.shapes:
        results.extend(_obstacle_results(rep, state, pruned, critical_ids, shaping, duals))
    clearance = None
    if c.shapes:
        clearance = max(0.0, geometry.polyline_clearance(c.shapes, x[:, c.odims]))
    _finite(x, sum(en.values()))
    _finite(np.concatenate(duals))
    qp = sol.qp
    return Reproduction.model_validate(
        {
            "reproduction": x.tolist(),
            "objective": float(sum(en.values())),
            "energies": en,
            "constraints": results,
            "pruned": pruned,
            "critical": critical_ids,
            "confidence": min(shaping) if shaping else None,
            "clearance": clearance,
            "solver": {
                "name": qp.solver,
                "status": qp.status,
                "iterations": state.iterations,
                "setup_ms": state.setup_ms,
                "solve_ms": state.solve_ms,
                "rounds": state.rounds,
                "kkt_residual": qp.kkt,
            },
            "segments": [
                {
                    "obstacle": p.obstacles[h.obstacle].id,
                    "segment": h.segment,
                    "node": h.node,
                    "dual": float(dv),
                }
                for h, dv in zip(sol.halfspaces, sol.hs_duals, strict=True)
            ],
        }
    )


def _obstacle_results(
    rep: Reproducer,
    state: State,
    pruned: list[str],
    critical_ids: list[str],
    shaping: list[float],
    duals: list[np.ndarray],
) -> list[dict]:
    """The result of every obstacle constraint present, obstacle by obstacle and node by
    node, its columns computed as arrays (a problem of N nodes has up to N per obstacle);
    adds the ids of the pruned ones and the critical ones, the critical set's shaping
    confidences and the duals (for the finiteness check)."""
    c = rep.c
    sol = state.sol
    x = sol.x
    st = sol.structure
    off = np.abs(x[:, c.odims] - c.anchors[:, c.odims]).sum(axis=1)
    position = np.full(len(c.specs), -1, dtype=np.int64)  # of each spec in the structure
    position[st.spec_array] = np.arange(len(st.spec_array))
    critical = np.zeros(len(c.specs), dtype=bool)
    critical[list(state.critical)] = True
    tight = 1e-7 * max(c.scale, 1e-12)
    sigma = state.sigma
    out: list[dict] = []
    for k, o in enumerate(c.problem.obstacles):
        oid = o.id
        specs_k = c.obstacle_specs[k]
        pos = position[specs_k]
        pruned.extend(f"obstacle:{oid}:{j}" for j in np.flatnonzero(pos < 0).tolist())
        nodes = np.flatnonzero(pos >= 0)
        s = specs_k[nodes]
        radius = c.radii[s]
        u = state.b[s] - radius
        value = off[nodes] - radius
        active = value >= u - tight
        crit = critical[s].tolist()
        dual = sol.dual_values[pos[nodes]]
        duals.append(dual)
        ids = [f"obstacle:{oid}:{j}" for j in nodes.tolist()]
        chosen = [cid for cid, cr in zip(ids, crit, strict=True) if cr]
        critical_ids.extend(chosen)
        shaping.extend([sigma] * len(chosen))
        out.extend(
            {
                "id": cid,
                "kind": "obstacle",
                "node": j,
                "dual": d,
                "active": a,
                "value": v,
                "radius": r,
                "perturbation": p,
                "dual_unique": un,
                "critical": cr,
                "confidence": sigma if cr else 0.0,
                "obstacle": oid,
            }
            for cid, j, d, a, v, r, p, un, cr in zip(
                ids,
                nodes.tolist(),
                dual.tolist(),
                active.tolist(),
                value.tolist(),
                radius.tolist(),
                u.tolist(),
                sol.dual_unique[pos[nodes]].tolist(),
                crit,
                strict=True,
            )
        )
    return out


def _finite(x: np.ndarray, *values: float) -> None:
    """Refuse a result that is not finite (it would leave as JSON nulls)."""
    if not (np.isfinite(x).all() and np.isfinite(values).all()):
        raise FloatingPointError("the result is not finite")


def _in_unit_size(
    problem: Problem, deadline: float | None, lengths: list[float] | None = None
) -> tuple[Scaling, Reproducer]:
    """The problem's scaling (`scaling.py`) and the problem compiled in unit size (its
    demonstrations' arrays reused when it is solved as given)."""
    demos = demos_of(problem)
    scaling = Scaling.of(problem, lengths or (), demos.samples)
    inner = scaling.problem(problem)
    return scaling, compile_problem(inner, deadline, demos if scaling.identity else None)


def solve(problem: Problem, *, time_limit: float | None = None) -> Reproduction:
    """Solve one problem: reproduction, every dual, confidence, clearance (in unit size:
    `scaling`; an answer that cannot be certified is refused as ill-conditioned)."""
    with certified(problem):
        scaling, rep = _in_unit_size(problem, _deadline(time_limit))
        out = reproduction(rep, rep.reproduce(), with_confidence=problem.confidence)
    return scaling.reproduction(out)


def sensitivity(
    request: SensitivityRequest,
    *,
    time_limit: float | None = None,
    progress: Progress | None = None,
) -> SensitivityResult:
    """Sweep the perturbation of one point constraint (set up once, warm-started; in unit
    size, refused as ill-conditioned when it cannot be certified). `progress` hears
    `(samples done, samples)`: (0, n) once set up, then as the path is read."""
    ends = [abs(u) for u in (request.u_min, request.u_max) if isinstance(u, float)]
    with certified(request.problem):
        scaling, rep = _in_unit_size(request.problem, _deadline(time_limit), ends)
        out = _sensitivity(scaling.sensitivity_request(request, rep.c.problem), rep, progress)
    return scaling.sensitivity(out)


def _sensitivity(
    request: SensitivityRequest, rep: Reproducer, progress: Progress | None = None
) -> SensitivityResult:
    problem = request.problem
    c = rep.c
    k = next(i for i, con in enumerate(problem.constraints) if con.id == request.constraint)
    con = problem.constraints[k]
    s = c.point_specs[k]
    state0 = rep.reproduce()
    dual0 = state0.sol.duals[s][0]
    x0 = state0.sol.x
    objective0 = float(sum(energies(problem, c.demos, c.el.node_of, x0).values()))
    uu, tol = rep.u_upper(k, state0) if dual0 > 0 else (con.perturbation, 0.0)
    u_min = -con.radius if request.u_min is None else request.u_min
    if request.u_max == "auto":
        span = uu - u_min
        u_max = uu + 0.25 * span if span > 0 else u_min + max(2 * con.radius, 1e-2 * c.scale)
    else:
        u_max = float(request.u_max)
    t0 = time.perf_counter()
    us = np.linspace(u_min, u_max, request.samples)
    if progress is not None:
        progress(0, len(us))
    path = rep.sweep(k, state0, us, progress)
    xs = np.stack([x for x, _ in path])
    objs = objectives(problem, c.demos, c.el.node_of, xs)
    duals = np.array([d for _, d in path], dtype=float)
    _finite(xs, objective0, dual0)
    _finite(np.concatenate([us, objs, duals]))
    lower = objective0 - dual0 * (us - con.perturbation)
    reps = xs.tolist() if request.reproductions else [None] * len(path)
    # the samples are the engine's own numbers (Python floats, lists of floats): built
    # without re-validation, which cost more than the whole sweep for small problems
    samples = [
        SensitivitySample.model_construct(
            u=u,
            objective=obj,
            dual=dual,
            lower_bound=low,
            confidence=confidence(uu, u, con.radius) if dual0 > 0 else 0.0,
            reproduction=x,
        )
        for u, obj, dual, low, x in zip(
            us.tolist(), objs.tolist(), duals.tolist(), lower.tolist(), reps, strict=True
        )
    ]
    return SensitivityResult.model_construct(
        constraint=con.id,
        radius=float(con.radius),
        objective0=objective0,
        dual0=float(dual0),
        u_upper=None if uu is None else float(uu),
        u_upper_tol=None if tol is None else float(tol),
        samples=samples,
        solver={"name": state0.sol.qp.solver, "sweep_ms": (time.perf_counter() - t0) * 1e3},
    )


def family(
    request: FamilyRequest,
    *,
    time_limit: float | None = None,
    progress: Progress | None = None,
) -> FamilyResult:
    """Reproductions at several obstacle confidence levels (set up once, warm-started; in
    unit size, refused as ill-conditioned when they cannot be certified). `progress`
    hears `(levels done, levels)`: (0, n) once set up, then after each level."""
    problem = request.problem
    total = len(request.levels)
    with certified(problem):
        scaling, rep = _in_unit_size(problem, _deadline(time_limit))
        out = []
        for level in request.levels:
            if progress is not None:
                progress(len(out), total)
            state = rep.reproduce(sigma=level)
            out.append(reproduction(rep, state, with_confidence=problem.confidence))
        if progress is not None:
            progress(total, total)
    return scaling.family(FamilyResult(levels=list(request.levels), reproductions=out))
