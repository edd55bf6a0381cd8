"""segment_clearance: the polyline, segments included, clears every obstacle.

Clearance is checked independently (`_reference.segment_signed_distance`: exact for a
sphere, a convex line search of the box's signed distance for a box), on random problems
and on the paper's obstacle problem, whose optimum otherwise cuts the box corner.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

sys.path.insert(0, str(Path(__file__).parent))
import _reference as ref

from springline.engine import InfeasibleError, solve
from springline.schemas import (
    BoxObstacle,
    Demonstration,
    PointConstraint,
    Problem,
    SphereObstacle,
)

GEOM_TOL = 1e-7


def with_(problem: Problem, **update) -> Problem:
    return Problem(**{**problem.model_dump(), **update})


def check_clear(problem: Problem, rep) -> list[str]:
    """Segments clear, engine clearance right, and every node constraint still holds."""
    msgs = []
    x = np.asarray(rep.reproduction, dtype=float)
    dims = problem.obstacle_dim_list
    for o in problem.obstacles:
        for i in range(len(x) - 1):
            sd = ref.segment_signed_distance(o, x[i], x[i + 1], dims)
            if sd < -GEOM_TOL * (1 + np.abs(x).max()):
                msgs.append(f"segment {i}-{i + 1} enters obstacle {o.id} by {-sd:.3g}")
    mine = ref.polyline_clearance(problem, x)
    if rep.clearance is None or abs(rep.clearance - mine) > 1e-6 * (1 + np.abs(x).max()):
        msgs.append(f"engine clearance {rep.clearance} != independent {mine}")
    # Node constraints (point and obstacle balls, at the problem's confidence) still hold.
    res_geom = ref.point_constraints(problem)
    for c in res_geom:
        if c.norm_value(x) - c.radius > c.perturbation + 1e-7 * (1 + np.abs(x).max()):
            msgs.append(f"{c.id} violated")
    a = ref.anchors(problem)
    radii = ref.obstacle_radii(problem)
    for o in problem.obstacles:
        for j in range(len(x)):
            if np.abs(x[j, dims] - a[j, dims]).sum() > radii[o.id][j] + 1e-7 * (1 + radii[o.id][j]):
                msgs.append(f"obstacle:{o.id}:{j} free ball violated")
    return msgs


def test_paper_obstacle_problem_segments_clear() -> None:
    d = ref.load_reference("obstacle_box2.json")
    if d is None:
        pytest.skip(ref.absent("obstacle_box2.json"))
    full = next(p for p in d["problems"] if p["id"] == "obstacle_full")
    off = ref.box_obstacle_problem(d, 0.0)
    on = ref.box_obstacle_problem(d, 0.0, segment_clearance=True)
    rep_off, rep_on = solve(off), solve(on)
    x_off = np.asarray(rep_off.reproduction)
    # Without the option: the paper's optimum, which cuts the corner.
    assert rep_off.objective == pytest.approx(full["p_star"], rel=1e-8)
    assert ref.polyline_signed_clearance(off, x_off) < -1e-3
    # With it: clear along every segment, at a (strictly) higher cost.
    assert not check_clear(on, rep_on)
    assert rep_on.objective > full["p_star"] * (1 + 1e-9)


def test_sphere_with_long_segments() -> None:
    """Six nodes around a ball: the chord between two nodes would cross it."""
    ang = np.linspace(np.pi, 0.0, 6)
    pts = np.column_stack([np.cos(ang), np.sin(ang)]) * 1.2
    problem = Problem(
        demonstrations=[Demonstration(points=pts.tolist())],
        stretch=5.0,
        bend=0.5,
        constraints=[
            PointConstraint(id="start", node=0, center=pts[0].tolist()),
            PointConstraint(id="goal", node=-1, center=pts[-1].tolist()),
        ],
        obstacles=[SphereObstacle(id="ball", center=[0.0, 0.0], radius=1.0)],
        segment_clearance=True,
    )
    off = solve(with_(problem, segment_clearance=False))
    assert ref.polyline_signed_clearance(problem, np.asarray(off.reproduction)) < -1e-3
    rep = solve(problem)
    assert not check_clear(problem, rep)
    assert rep.objective >= off.objective * (1 - 1e-10)


@settings(
    max_examples=25,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(ref.problems(with_obstacles=True))
def test_random_segments_clear(problem: Problem) -> None:
    off_problem = problem
    try:
        base = ref.solve(off_problem)
    except ref.RefInfeasible:
        assume(False)
        return
    on_problem = with_(problem, segment_clearance=True)
    try:
        rep = solve(on_problem)
    except InfeasibleError:
        # Allowed only where the half-space rows cannot be had; not checkable here.
        assume(False)
        return
    msgs = check_clear(on_problem, rep)
    # Extra rows only restrict (the critical set is the paper's problem's, docs/engine.md):
    # the cost cannot fall below the paper's problem, and the critical set is the same.
    if rep.objective < base.objective - 1e-8 * max(1.0, abs(base.objective)):
        msgs.append(f"objective {rep.objective} below the unrestricted {base.objective}")
    if sorted(rep.critical) != sorted(base.critical):
        msgs.append(f"critical set {sorted(rep.critical)} != paper's {sorted(base.critical)}")
    # Lazily added: when the paper's optimum already clears every segment, nothing changes,
    # with pruning on or off.
    if ref.polyline_signed_clearance(off_problem, base.x) > 1e-6:
        msgs += [f"clear already: {m}" for m in ref.compare(off_problem, rep, base)]
    assert not msgs, "\n".join([*msgs, f"problem: {on_problem.model_dump_json()}"])


# A 3-D problem (hypothesis-found) where the paper's optimum clears every segment, but the
# pruned candidate of the first round crosses sphere s1 on segment 4.
LAZY_ROW_POINTS = [
    [-0.34478453008595655, 1.2132635753734173, -0.39989137375404143],
    [-0.30562460920684764, 1.4241691772327272, -0.27870177646215655],
    [-0.2161414359432974, 1.4164372414296413, -0.15142233540818273],
    [-0.08575932126224478, 1.195804954169963, -0.032664885648353195],
    [0.06581020959568099, 0.8464456293541762, 0.06578067078320765],
    [0.21755089155994636, 0.48150525254618814, 0.13342674219925318],
    [0.3534722078375704, 0.20126627756309295, 0.16366060562699827],
    [0.4678916293269775, 0.053866767474612796, 0.1517599227761235],
    [0.5683863899371985, 0.01082786931390814, 0.10084543565878074],
    [0.6710554412524529, -0.008039143032592178, 0.02027210049663871],
    [0.7936948928920323, -0.0990497200650251, -0.07081760297951115],
    [0.9486269686313193, -0.3293267467031779, -0.14749498240816392],
    [1.1345680032636631, -0.6950713917242243, -0.18462703405778946],
    [1.3379285101469056, -1.128141945576068, -0.16132342925533566],
    [1.5346957990327477, -1.5149666512921842, -0.07203356892740886],
]
LAZY_ROW_SPHERES = [
    {
        "id": "s0",
        "center": [0.18625798575468888, -0.4123894107014473, 0.10084543565878074],
        "radius": 0.3565992507261191,
    },
    {
        "id": "s1",
        "center": [0.6160559631845302, 1.1927897034337158, -0.032664885648353195],
        "radius": 0.6353640324516965,
    },
]


# A 3-D problem (hypothesis-found) at obstacle confidence 0.4: the paper's optimum clears
# every segment, but the critical-set solve at sigma_s = 0 crosses sphere s0 on segment 19.
CRITICAL_ROW_POINTS = [
    [0.5563234618076109, 1.0202860225954253, -0.10125737459237186],
    [0.24553874596205044, -0.2423377867940767, 0.02147582021898536],
    [0.9584107038020004, 0.37378316856799787, -0.6986099694750355],
    [0.7199938550044185, 1.1944119939213385, -1.660554753540386],
]


def critical_row_problem() -> Problem:
    return Problem(
        demonstrations=[Demonstration(points=CRITICAL_ROW_POINTS)],
        nodes=25,
        stretch=0.05,
        bend=0.0,
        normalize=False,
        constraints=[
            PointConstraint(
                id="p0",
                node=0,
                center=[0.5944942454896648, 1.0438404258482166, -0.003685317675802935],
            ),
            PointConstraint(
                id="p1",
                node=24,
                center=[0.6645913371484347, 1.2327249160199283, -1.7180269739194476],
            ),
        ],
        obstacles=[
            SphereObstacle(
                id="s0",
                center=[0.6815265200802271, 0.642714018137091, -1.2998254595158796],
                radius=0.18097177441061632,
            ),
            BoxObstacle(
                id="b1",
                min=[-0.32333026276033505, 0.17661248635163956, -0.3604891424151163],
                max=[0.1919324685505499, 0.8692262181052366, 0.31139088674456916],
            ),
        ],
        obstacle_dims=[0, 1],
        obstacle_confidence=0.4,
        prune=False,
        segment_clearance=True,
    )


def lazy_row_problem(prune: bool) -> Problem:
    return Problem(
        demonstrations=[Demonstration(points=LAZY_ROW_POINTS)],
        nodes=15,
        stretch=20.0,
        bend=0.0,
        obstacles=[SphereObstacle(**o) for o in LAZY_ROW_SPHERES],
        obstacle_dims=[0, 1],
        prune=prune,
        segment_clearance=True,
    )


@pytest.mark.parametrize("case", ["unpruned", "pruned", "critical-set solve"])
def test_lazy_segment_rows_only_when_needed(case: str) -> None:
    """When the paper's optimum already clears every segment, segment_clearance changes nothing
    (rows are added lazily, for segments that would cross)."""
    problem = {
        "unpruned": lambda: lazy_row_problem(False),
        "pruned": lambda: lazy_row_problem(True),
        "critical-set solve": critical_row_problem,
    }[case]()
    off = with_(problem, segment_clearance=False)
    base = ref.solve(off)
    assert ref.polyline_signed_clearance(off, base.x) > 1e-3
    rep = solve(problem)
    assert not check_clear(problem, rep)
    msgs = ref.compare(off, rep, base)
    assert not msgs, "\n".join(msgs)
