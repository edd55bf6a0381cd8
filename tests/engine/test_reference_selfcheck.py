"""The reference itself is right: it lands on the paper's reference numbers.

`_reference.py` is the yardstick of the engine's agreement tests, so it is checked
first against `../shared/data/reference/*.json` (Clarabel at 1e-12 on the authors'
problems) and against first principles (KKT, geometry by brute force).
"""

from __future__ import annotations

import sys
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import _reference as ref

from springline.schemas import (
    BoxObstacle,
    Demonstration,
    PointConstraint,
    Problem,
    SphereObstacle,
)

NAMES = ["via_point_1d.json", "obstacle_box2.json", "jaco_box_pushing.json"]


def _data(name: str) -> dict:
    data = ref.load_reference(name)
    if data is None:
        pytest.skip(ref.absent(name))
    return data


def _cases() -> list[tuple[str, str]]:
    out = []
    for name in NAMES:
        data = ref.load_reference(name)
        ids = [p["id"] for p in data["problems"]] if data else ["absent"]
        out += [(name, i) for i in ids]
    return out


def _problem(name: str, pid: str) -> dict:
    data = _data(name)
    return next(p for p in data["problems"] if p["id"] == pid)


def dual_close(a: float, b: float, scale: float, rtol: float = 1e-6) -> bool:
    """|a - b| <= rtol max(|a|, |b|) + 1e-8 max(1, scale) (the absolute floor)."""
    return abs(a - b) <= rtol * max(abs(a), abs(b)) + 1e-8 * max(1.0, scale)


@pytest.mark.parametrize(("name", "pid"), _cases())
def test_reference_matches_paper_data(name: str, pid: str) -> None:
    p = _problem(name, pid)
    problem = ref.problem_from_reference(p)
    res = ref.solve(problem)
    assert res.objective == pytest.approx(p["p_star"], rel=1e-10)
    assert sum(res.energies.values()) == pytest.approx(res.objective, rel=1e-14)
    xr = np.asarray(p["repro"])
    assert np.max(np.abs(res.x - xr)) <= 1e-7 * (1 + np.max(np.abs(xr)))
    scale = max(p["duals"])
    for jc, rc in zip(p["constraints"], res.constraints, strict=True):
        assert rc.id == jc["name"]
        assert rc.dual_unique == jc["dual_unique"], rc.id
        want = jc["dual"] if jc["dual_unique"] else jc["dual_min"]
        assert dual_close(rc.dual, want, scale), (rc.id, rc.dual, want)
        if jc["dual"] > 1e-6 * scale:
            assert rc.active, rc.id


@pytest.mark.parametrize(("name", "pid"), _cases())
def test_reference_answer_satisfies_kkt(name: str, pid: str) -> None:
    problem = ref.problem_from_reference(_problem(name, pid))
    res = ref.solve(problem)
    k = ref.kkt(problem, res.x, [(c, c.dual) for c in res.constraints])
    assert k.stationarity <= 1e-10
    assert k.primal <= 1e-9
    assert k.complementarity <= 1e-10
    assert k.dual_sign == 0.0


def test_kkt_checker_rejects_wrong_duals() -> None:
    problem = ref.problem_from_reference(_problem("via_point_1d.json", "via_1d"))
    res = ref.solve(problem)
    items = [(c, c.dual) for c in res.constraints]
    assert ref.kkt(problem, res.x, items).stationarity <= 1e-12
    # The via dual off by 1e-4 relative, or a pinned multiplier below its minimum: caught.
    bad = [(c, lam * (1 + 1e-4) if c.id == "via" else lam) for c, lam in items]
    assert ref.kkt(problem, res.x, bad).stationarity > 1e-6
    low = [(c, lam * 0.99 if c.id == "start" else lam) for c, lam in items]
    assert ref.kkt(problem, res.x, low).stationarity > 1e-4
    # A larger-than-minimal pinned multiplier is still valid (the interval of multipliers).
    high = [(c, lam * 2 if c.id == "start" else lam) for c, lam in items]
    assert ref.kkt(problem, res.x, high).stationarity <= 1e-12
    # A moved reproduction is not stationary.
    x = res.x.copy()
    x[10] += 1e-3
    assert ref.kkt(problem, x, items).stationarity > 1e-6


def test_reference_sweep_matches_paper_data() -> None:
    data = _data("via_point_1d.json")
    sweep = data["sweeps"][0]
    problem = ref.problem_from_reference(data["problems"][0])
    cid = problem.constraints[sweep["constraint_index"]].id
    scale = max(data["problems"][0]["duals"])
    for u, p_star, lam in zip(sweep["u"], sweep["p_star"], sweep["dual_via"], strict=True):
        obj, dual = ref.dual_at(problem, cid, u)
        assert obj == pytest.approx(p_star, rel=1e-10)
        assert dual_close(dual, lam, scale), (u, dual, lam)


def test_obstacle_experiment_engine_way_matches_paper_data() -> None:
    """Box obstacle + critical set (engine semantics) lands on the reference's sf problems.

    The reference's `sf` scales the radius of the selected constraints (sf = 0 pins those
    nodes); in the engine's terms that is obstacle confidence sigma_s = 1 - sf.
    """
    data = _data("obstacle_box2.json")
    full = next(p for p in data["problems"] if p["id"] == "obstacle_full")
    radii = ref.obstacle_radii(ref.box_obstacle_problem(data, 0.0))["box"]
    np.testing.assert_allclose(radii, data["manhattan_radius_per_node"], rtol=1e-12, atol=1e-12)
    problem0 = ref.box_obstacle_problem(data, 0.0)
    np.testing.assert_allclose(ref.anchors(problem0), np.asarray(full["demo"]), atol=1e-12)
    for p in data["problems"]:
        if p["id"] == "no_obstacle":
            continue
        sf = p.get("sf", 1.0)
        res = ref.solve(ref.box_obstacle_problem(data, 1.0 - sf))
        crit = sorted(int(c.split(":")[-1]) for c in res.critical)
        assert crit == data["selected_nodes_abs_dual_gt_1e_3"]
        assert res.objective == pytest.approx(p["p_star"], rel=1e-10), p["id"]
        xr = np.asarray(p["repro"])
        assert np.max(np.abs(res.x - xr)) <= 1e-7 * (1 + np.max(np.abs(xr)))
        by_id = res.by_id()
        scale = max(p["duals"])
        for jc in p["constraints"]:
            name = jc["name"]
            cid = f"obstacle:box:{name[4:]}" if name.startswith("obs_") else name
            rc = by_id[cid]
            assert rc.dual_unique == jc["dual_unique"], cid
            want = jc["dual"] if jc["dual_unique"] else jc["dual_min"]
            assert dual_close(rc.dual, want, scale), (p["id"], cid, rc.dual, want)
        # The dropped constraints of the reference are all slack here (data/README).
        kept = {f"obstacle:box:{c['name'][4:]}" for c in p["constraints"]}
        for c in res.constraints:
            if c.kind == "obstacle" and c.id not in kept:
                assert c.dual <= 1e-8 * scale, c.id


def test_paper_obstacle_optimum_cuts_the_box_corner() -> None:
    """The paper's optimum keeps every node outside the box, yet a segment enters it."""
    data = _data("obstacle_box2.json")
    full = next(p for p in data["problems"] if p["id"] == "obstacle_full")
    problem = ref.box_obstacle_problem(data, 0.0)
    x = np.asarray(full["repro"])
    box = problem.obstacles[0]
    assert min(ref.signed_distance(box, p, [0, 1]) for p in x) >= -1e-7
    assert ref.polyline_signed_clearance(problem, x) < -1e-3
    assert ref.polyline_clearance(problem, x) == 0.0


def test_sphere_l1_distance_against_socp() -> None:
    rng = np.random.default_rng(7)
    for _ in range(12):
        d = int(rng.integers(1, 4))
        c = rng.normal(size=d)
        r = float(rng.uniform(0.1, 1.0))
        p = c + rng.normal(size=d) * 2
        q = cp.Variable(d)
        prob = cp.Problem(cp.Minimize(cp.norm1(p - q)), [cp.norm2(q - c) <= r])
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        assert prob.status == "optimal"
        assert ref.sphere_l1_distance(c, r, p) == pytest.approx(prob.value, rel=1e-8, abs=1e-9)


def test_segment_signed_distance_against_sampling() -> None:
    rng = np.random.default_rng(11)
    dims = [0, 1, 2]
    for _ in range(20):
        lo = rng.normal(size=3)
        box = BoxObstacle(id="b", min=list(lo), max=list(lo + rng.uniform(0.2, 1.0, size=3)))
        ball = SphereObstacle(id="s", center=list(rng.normal(size=3)), radius=0.5)
        p, q = rng.normal(size=3) * 1.5, rng.normal(size=3) * 1.5
        ts = np.linspace(0.0, 1.0, 5001)
        for o in (box, ball):
            sampled = min(ref.signed_distance(o, p + t * (q - p), dims) for t in ts)
            exact = ref.segment_signed_distance(o, p, q, dims)
            assert exact <= sampled + 1e-12
            assert exact >= sampled - 1e-3  # sampling resolution


def test_box_signed_distance_known_values() -> None:
    box = BoxObstacle(id="b", min=[0.0, 0.0], max=[1.0, 2.0])
    assert ref.signed_distance(box, np.array([0.5, 1.0]), [0, 1]) == pytest.approx(-0.5)
    assert ref.signed_distance(box, np.array([2.0, 3.0]), [0, 1]) == pytest.approx(np.sqrt(2))
    assert ref.signed_distance(box, np.array([-1.0, 1.0]), [0, 1]) == pytest.approx(1.0)
    # Over dims [0] only the box is a slab: y does not matter.
    assert ref.signed_distance(box, np.array([0.5, 9.0]), [0]) == pytest.approx(-0.5)


def test_association_and_anchors() -> None:
    pts = [[0.0, 0.0], [1.0, 2.0], [3.0, 3.0], [4.0, 1.0]]
    demo = Demonstration(points=pts)
    np.testing.assert_array_equal(ref.time_association(demo, 4), [0, 1, 2, 3])
    np.testing.assert_array_equal(ref.time_association(demo, 7), [0, 2, 4, 6])
    timed = Demonstration(points=pts, times=[0.0, 0.1, 0.9, 1.0])
    np.testing.assert_array_equal(ref.time_association(timed, 11), [0, 1, 9, 10])
    problem = Problem(demonstrations=[demo])
    np.testing.assert_allclose(ref.anchors(problem), pts)
    two = Problem(
        demonstrations=[demo, Demonstration(points=[[0.0, 1.0], [4.0, 1.0]], weight=3.0)],
        nodes=3,
    )
    # Node 1 is s = 0.5: demo 1 interpolates to (2, 2.5), demo 2 to (2, 1); weights 1 and 3.
    np.testing.assert_allclose(ref.anchors(two)[1], [2.0, (2.5 + 3 * 1.0) / 4])
    assert ref.gamma(two) == pytest.approx(1 / (4 + 3 * 2))


def test_linf_and_l1_duals_by_finite_differences() -> None:
    """dp*/du = -lambda for a unique dual, for both norms, by central differences."""
    t = np.linspace(0, 1, 12)
    pts = np.column_stack([np.sin(3 * t), np.cos(2 * t), t]).tolist()
    for norm in ("l1", "linf"):
        problem = Problem(
            demonstrations=[Demonstration(points=pts)],
            constraints=[
                PointConstraint(id="start", node=0, center=pts[0]),
                PointConstraint(
                    id="via", node=6, center=[1.2, 0.0, 0.3], radius=0.2, norm=norm, dims=[0, 1]
                ),
            ],
            segment_clearance=False,
        )
        res = ref.solve(problem)
        lam = res.by_id()["via"].dual
        assert lam > 1e-3
        h = 1e-5
        up = ref.solve(problem, perturbations={"via": h}).objective
        down = ref.solve(problem, perturbations={"via": -h}).objective
        assert -(up - down) / (2 * h) == pytest.approx(lam, rel=1e-5)
