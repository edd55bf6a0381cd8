"""The paper's three experiments, against the reference data (`../shared/data/reference`).

Objectives within 1e-8 relative, reproductions, unique duals within 1e-6 relative (plus an
absolute floor of 1e-8 of the largest dual: the reference file's own duals carry errors of a
few 1e-6 on small obstacle duals; see test_reference_selfcheck), and the smallest multiplier
of pinned constraints. The 1-D 50-sample sweep, which flattens where the via dual reaches
zero. The obstacle experiment built the engine's way (box obstacle, critical set; the
reference's `sf` scales the radius, so sigma_s = 1 - sf): avoided at every confidence level,
closer to the demonstration as confidence rises. The Jaco experiment at sf 0, 0.5, 1.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import _reference as ref

from springline.engine import family, sensitivity, solve
from springline.engine.examples import (
    douglas_peucker,
    jaco_box_problem,
    obstacle_problem,
    recording,
    via_point_problem,
)
from springline.schemas import FamilyRequest, Problem, SensitivityRequest

NAMES = ["via_point_1d.json", "obstacle_box2.json", "jaco_box_pushing.json"]


def data(name: str) -> dict:
    d = ref.load_reference(name)
    if d is None:
        pytest.skip(ref.absent(name))
    return d


def cases() -> list[tuple[str, str]]:
    out = []
    for name in NAMES:
        d = ref.load_reference(name)
        out += [(name, p["id"]) for p in d["problems"]] if d else [(name, "absent")]
    return out


def expected(p: dict, *, engine_ids: bool = False) -> dict[str, tuple[float, bool]]:
    """id -> (dual, or dual_min when pinned; dual_unique) of a reference problem."""
    out = {}
    for c in p["constraints"]:
        cid = c["name"]
        if engine_ids and cid.startswith("obs_"):
            cid = f"obstacle:box:{cid[4:]}"
        out[cid] = (c["dual"] if c["dual_unique"] else c["dual_min"], c["dual_unique"])
    return out


def against_data(rep, p: dict, *, engine_ids: bool = False) -> list[str]:
    msgs = []
    if abs(rep.objective - p["p_star"]) > 1e-8 * abs(p["p_star"]):
        msgs.append(f"objective {rep.objective!r} != {p['p_star']!r}")
    x, xr = np.asarray(rep.reproduction), np.asarray(p["repro"])
    dx = float(np.max(np.abs(x - xr)))
    if dx > 1e-6 * (1 + np.max(np.abs(xr))):
        msgs.append(f"reproduction differs by {dx:.3g}")
    scale = max(p["duals"])
    engine = {c.id: c for c in rep.constraints}
    for cid, (want, unique) in expected(p, engine_ids=engine_ids).items():
        ec = engine.get(cid)
        if ec is None:
            msgs.append(f"{cid}: missing from the result (pruned: {cid in rep.pruned})")
            continue
        if ec.dual_unique != unique:
            msgs.append(f"{cid}: dual_unique {ec.dual_unique} != {unique}")
        if abs(ec.dual - want) > ref.dual_tol(ec.dual, want, scale):
            msgs.append(f"{cid}: dual {ec.dual!r} != {'dual' if unique else 'dual_min'} {want!r}")
    return msgs


@pytest.mark.parametrize(("name", "pid"), cases())
def test_reference_problem(name: str, pid: str) -> None:
    """Every reference problem, each constraint a point constraint, as the authors pose it."""
    p = next(q for q in data(name)["problems"] if q["id"] == pid)
    problem = ref.problem_from_reference(p)
    rep = solve(problem)
    msgs = against_data(rep, p)
    msgs += [f"vs reference: {m}" for m in ref.compare(problem, rep, ref.solve(problem))]
    assert not msgs, "\n".join(msgs)


def test_via_1d_sweep() -> None:
    d = data("via_point_1d.json")
    sweep = d["sweeps"][0]
    problem = ref.problem_from_reference(d["problems"][0], confidence=True)
    cid = problem.constraints[sweep["constraint_index"]].id
    u = np.asarray(sweep["u"])
    result = sensitivity(
        SensitivityRequest(
            problem=problem, constraint=cid, u_min=float(u[0]), u_max=float(u[-1]), samples=len(u)
        )
    )
    got_u = np.array([s.u for s in result.samples])
    np.testing.assert_allclose(got_u, u, rtol=0, atol=1e-12)
    p = np.array([s.objective for s in result.samples])
    lam = np.array([s.dual for s in result.samples])
    np.testing.assert_allclose(p, sweep["p_star"], rtol=1e-8)
    scale = max(d["problems"][0]["duals"])
    for got, want in zip(lam, sweep["dual_via"], strict=True):
        assert abs(got - want) <= ref.dual_tol(got, want, scale), (got, want)
    for smp, want in zip(result.samples, sweep["repro"], strict=True):
        assert smp.reproduction is not None
        np.testing.assert_allclose(np.asarray(smp.reproduction).ravel(), want, atol=1e-6)
    lb = np.asarray(sweep["lower_bound_p0_minus_lambda_u"])
    np.testing.assert_allclose([s.lower_bound for s in result.samples], lb, rtol=1e-8)


def test_via_1d_sweep_flattens_where_the_dual_reaches_zero() -> None:
    d = data("via_point_1d.json")
    sweep = d["sweeps"][0]
    problem = ref.problem_from_reference(d["problems"][0], confidence=True)
    cid = problem.constraints[sweep["constraint_index"]].id
    # The last linear piece of the reference dual crosses zero at the breakpoint.
    u, lam = np.asarray(sweep["u"]), np.asarray(sweep["dual_via"])
    k = int(np.max(np.nonzero(lam > 1e-6)[0]))
    slope = (lam[k - 1] - lam[k]) / (u[k] - u[k - 1])
    breakpoint = u[k] + lam[k] / slope
    result = sensitivity(
        SensitivityRequest(problem=problem, constraint=cid, u_min=0.0, u_max=0.25, samples=50)
    )
    assert result.u_upper == pytest.approx(breakpoint, abs=1e-8)
    past = [s for s in result.samples if s.u > result.u_upper]
    before = [s for s in result.samples if s.u < result.u_upper]
    assert len(past) >= 5 and len(before) >= 40
    flat = np.array([s.objective for s in past])
    assert np.ptp(flat) <= 1e-10 * flat[0]
    assert max(s.dual for s in past) <= 1e-8
    assert min(s.dual for s in before) > 1e-3
    # Strictly falling before the breakpoint.
    pb = np.array([s.objective for s in before])
    assert np.all(np.diff(pb) < 0)
    # The via point's u_upper and confidence in solve agree with the sweep.
    via = next(c for c in solve(problem).constraints if c.id == cid)
    assert via.u_upper == pytest.approx(breakpoint, abs=1e-8)
    assert via.confidence == pytest.approx((breakpoint - 0.0) / (breakpoint + 0.01), abs=1e-8)


def sf_problems(d: dict) -> list[dict]:
    return [p for p in d["problems"] if p["id"].startswith("obstacle_sf")]


@pytest.mark.parametrize("prune", [True, False])
def test_obstacle_experiment_engine_way(prune: bool) -> None:
    """Box obstacle + critical set at sigma_s = 1 - sf lands on every obstacle_sf* problem."""
    d = data("obstacle_box2.json")
    full = next(p for p in d["problems"] if p["id"] == "obstacle_full")
    rep0 = solve(ref.box_obstacle_problem(d, 0.0, prune=prune))
    msgs = against_data(rep0, full, engine_ids=True) if not prune else []
    crit = sorted(int(c.split(":")[-1]) for c in rep0.critical)
    if crit != d["selected_nodes_abs_dual_gt_1e_3"]:
        msgs.append(f"critical set {crit} != {d['selected_nodes_abs_dual_gt_1e_3']}")
    for p in sf_problems(d):
        sigma = 1.0 - p["sf"]
        problem = ref.box_obstacle_problem(d, sigma, prune=prune)
        rep = solve(problem)
        msgs += [f"{p['id']}: {m}" for m in against_data(rep, p, engine_ids=True)]
        msgs += [f"{p['id']} vs ref: {m}" for m in ref.compare(problem, rep, ref.solve(problem))]
        for c in rep.constraints:
            if c.critical and c.confidence != pytest.approx(sigma, abs=1e-12):
                msgs.append(f"{p['id']}: {c.id} confidence {c.confidence} != {sigma}")
        if rep.confidence is None or abs(rep.confidence - sigma) > 1e-12:
            msgs.append(f"{p['id']}: overall confidence {rep.confidence} != {sigma}")
    assert not msgs, "\n".join(msgs)


def test_obstacle_family_equals_single_solves() -> None:
    d = data("obstacle_box2.json")
    levels = [1.0 - p["sf"] for p in sf_problems(d)]
    problem = ref.box_obstacle_problem(d, 0.0)
    fam = family(FamilyRequest(problem=problem, levels=levels))
    assert fam.levels == levels
    for level, rep, p in zip(levels, fam.reproductions, sf_problems(d), strict=True):
        msgs = against_data(rep, p, engine_ids=True)
        assert not msgs, f"level {level}: " + "\n".join(msgs)


LEVELS = [0.0, 0.1, 0.25, 0.4, 0.5, 0.6, 0.75, 0.9, 1.0]


@pytest.mark.parametrize("segments", [False, True])
def test_obstacle_avoided_at_every_confidence_level(segments: bool) -> None:
    d = data("obstacle_box2.json")
    problem = ref.box_obstacle_problem(d, 0.0, segment_clearance=segments)
    box = problem.obstacles[0]
    fam = family(FamilyRequest(problem=problem, levels=LEVELS))
    for level, rep in zip(LEVELS, fam.reproductions, strict=True):
        x = np.asarray(rep.reproduction)
        node_sd = min(ref.signed_distance(box, p, [0, 1]) for p in x)
        assert node_sd >= -1e-7, f"level {level}: a node is inside the box ({node_sd})"
        mine = ref.polyline_signed_clearance(problem, x)
        assert rep.clearance is not None
        assert rep.clearance == pytest.approx(max(0.0, mine), abs=1e-6), level
        if segments:
            assert mine >= -1e-7, f"level {level}: a segment enters the box ({mine})"
    if not segments:
        # The paper's own optimum (sigma_s = 0) cuts the corner of the box.
        x0 = np.asarray(fam.reproductions[0].reproduction)
        assert ref.polyline_signed_clearance(problem, x0) < -1e-3
        assert fam.reproductions[0].clearance == pytest.approx(0.0, abs=1e-9)


def test_higher_confidence_stays_closer_to_the_demonstration() -> None:
    d = data("obstacle_box2.json")
    problem = ref.box_obstacle_problem(d, 0.0)
    demo = np.asarray(problem.demonstrations[0].points)
    radii = ref.obstacle_radii(problem)["box"]
    fam = family(FamilyRequest(problem=problem, levels=LEVELS))
    critical = sorted(int(c.split(":")[-1]) for c in fam.reproductions[0].critical)
    assert critical
    on_critical, total = [], []
    for level, rep in zip(LEVELS, fam.reproductions, strict=True):
        dev = np.abs(np.asarray(rep.reproduction) - demo).sum(axis=1)
        # Critical nodes stay within (1 - sigma_s) D_j of the demonstration.
        assert np.all(dev[critical] <= (1 - level) * radii[critical] + 1e-7), level
        on_critical.append(float(dev[critical].sum()))
        total.append(float(dev.sum()))
    assert np.all(np.diff(on_critical) < 0), on_critical
    assert on_critical[-1] <= 1e-7
    # On this experiment the whole reproduction moves closer too, in total L1 deviation
    # (its sum of squares does not: pinning the critical nodes bends the rest further).
    assert np.all(np.diff(total) < 0), total


def test_jaco_confidence_levels_closer_to_demonstration() -> None:
    """sf = radius scale 0, 0.5, 1 (the authors' confidence 1 - sf): deviation grows with sf."""
    d = data("jaco_box_pushing.json")
    devs = []
    for p in d["problems"]:
        rep = solve(ref.problem_from_reference(p))
        assert not against_data(rep, p)
        x, demo = np.asarray(rep.reproduction), np.asarray(p["demo"])
        l1 = np.abs(x - demo)[:, :2].sum(axis=1)
        assert np.all(l1 <= p["sf"] * 0.05 + 1e-9)
        devs.append(float(np.sum((x - demo) ** 2)))
    assert devs == sorted(devs) and devs[0] < devs[-1]


def test_paper_problem_built_from_data_is_the_papers() -> None:
    """Guard the test inputs themselves: the 1-D demo is the example's (the paper's formula)."""
    p = data("via_point_1d.json")["problems"][0]
    example = via_point_problem()
    demo = np.asarray(example.demonstrations[0].points).ravel()
    np.testing.assert_allclose(np.asarray(p["demo"]).ravel(), demo, atol=1e-12)
    problem: Problem = ref.problem_from_reference(p)
    assert problem.normalize is False and problem.stretch == 8.0 and problem.bend == 8.0
    assert (example.normalize, example.stretch, example.bend) == (False, 8.0, 8.0)
    ours = {c.id: (c.node % len(demo), c.radius) for c in example.constraints}
    theirs = {c["name"]: (c["node"], c["r"]) for c in p["constraints"]}
    assert list(ours.values()) == list(theirs.values())


def test_paper_path_simplification_is_the_authors() -> None:
    """douglas_peucker (distance to the chord line) picks the authors' nodes: the Jaco
    experiment's 50 of 248 samples and the obstacle experiment's 100 of 1000."""
    jaco = data("jaco_box_pushing.json")
    obstacle = data("obstacle_box2.json")
    pushing = recording("jaco_box_pushing.h5")  # in the repository: never skips
    import h5py

    with h5py.File(pushing, "r") as f:
        positions = np.asarray(f["cartesian_info/positions"], dtype=float)
    assert douglas_peucker(positions, 50).tolist() == jaco["downsample_indices"]
    raw = np.asarray(obstacle["raw_demo_before_downsampling"], dtype=float)
    demo = np.asarray(obstacle["problems"][0]["demo"], dtype=float)
    assert np.array_equal(raw[douglas_peucker(raw, 100)], demo)
    # and the example problems are built from exactly those demonstrations
    np.testing.assert_array_equal(np.asarray(obstacle_problem().demonstrations[0].points), demo)
    np.testing.assert_array_equal(
        np.asarray(jaco_box_problem().demonstrations[0].points),
        positions[jaco["downsample_indices"]],
    )
