"""The view's scene and panel, read through viser's own server-side handles (in process)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import viser

from springline import engine
from springline.schemas import FamilyRequest, SensitivityRequest
from springline.viewer import figures
from springline.viewer.app import Viewer
from springline.viewer.geometry import ball_mesh
from springline.viewer.load import load

from .problems import box_problem, helix_problem

LEVELS = [0.0, 0.5, 1.0]


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def box_view(server: viser.ViserServer, tmp_path_factory: pytest.TempPathFactory) -> Viewer:
    path = tmp_path_factory.mktemp("view") / "box.json"
    path.write_text(box_problem().model_dump_json())
    return Viewer(server, load(path), LEVELS)


def test_every_node_is_drawn_coloured_by_its_confidence(box_view: Viewer) -> None:
    rep = engine.solve(box_problem())
    shaped = box_view.handles["/reproduction/nodes"]
    free = box_view.handles["/reproduction/nodes_free"]
    assert len(shaped.points) + len(free.points) == box_problem().n_nodes
    conf = figures.node_confidence(rep, box_problem().n_nodes)
    assert len(shaped.points) == int(np.sum(~np.isnan(conf)))
    np.testing.assert_allclose(
        shaped.points[:, :2], np.asarray(rep.reproduction)[~np.isnan(conf)], atol=1e-6
    )
    np.testing.assert_array_equal(shaped.colors, figures.confidence_colours(conf[~np.isnan(conf)]))
    assert np.all(free.colors == figures.FREE)
    assert np.all(shaped.points[:, 2] == 0.0)  # 2-D in the z = 0 plane


def test_constraints_are_l1_balls_with_id_dual_and_confidence(box_view: Viewer) -> None:
    rep = engine.solve(box_problem())
    results = {c.id: c for c in rep.constraints if c.kind == "point"}
    for c in box_problem().constraints:
        mesh = box_view.handles[f"/constraints/{c.id}"]
        assert isinstance(mesh, viser.MeshHandle)
        assert mesh.vertices.shape == (4, 3)  # a diamond in the plane
        shown = max(c.radius, 0.01 * box_view.scale)
        np.testing.assert_allclose(np.abs(mesh.vertices).max(), shown, rtol=1e-6)
        np.testing.assert_allclose(mesh.position[:2], c.center, atol=1e-6)
        label = box_view.handles[f"/constraint_labels/{c.id}"]
        assert label.text.startswith(c.id)
        assert f"λ={results[c.id].dual:.4g}" in label.text
        assert f"σ={results[c.id].confidence:.2f}" in label.text
    assert "(pinned)" in box_view.handles["/constraint_labels/start"].text


def test_obstacles_and_critical_nodes(box_view: Viewer) -> None:
    rep = engine.solve(box_problem())
    box = box_view.handles["/obstacles/box"]
    np.testing.assert_allclose(box.dimensions[:2], [0.4, 0.5], atol=1e-6)
    np.testing.assert_allclose(box.position[:2], [1.1, 0.25], atol=1e-6)
    critical = sorted({int(cid.rsplit(":", 1)[1]) for cid in rep.critical})
    assert critical and box_view.critical_nodes(rep) == critical
    marks = box_view.handles["/critical"]
    np.testing.assert_allclose(
        marks.points[:, :2], np.asarray(rep.reproduction)[critical], atol=1e-6
    )
    assert box_view.handles["/obstacle_labels/box"].text == "obstacle box"


def test_sweep_on_demand_matches_the_engine(box_view: Viewer) -> None:
    assert box_view.dropdown.value == "via"  # the most binding constraint
    sweep = box_view.compute_sweep("via", samples=20)
    ref = engine.sensitivity(
        SensitivityRequest(problem=box_problem(), constraint="via", samples=20)
    )
    assert sweep.u_upper == pytest.approx(ref.u_upper, abs=1e-12)
    chart = box_view.sweep_plot  # viser's uPlot chart: u, p*(u), lower bound, u_upper line
    assert chart is not None and len(chart.data) == len(chart.series) == 4
    u, p, lb, line = chart.data
    curve = ~np.isnan(p)
    np.testing.assert_array_equal(u[curve], [s.u for s in sweep.samples])
    np.testing.assert_array_equal(p[curve], [s.objective for s in sweep.samples])
    np.testing.assert_array_equal(lb[curve], [s.lower_bound for s in sweep.samples])
    assert np.all(np.isnan(lb[~curve])) and np.sum(~np.isnan(line)) == 2
    np.testing.assert_array_equal(u[~np.isnan(line)], [sweep.u_upper] * 2)
    assert np.nanmin(line) < np.nanmin(p) < np.nanmax(p) < np.nanmax(line)
    assert np.all(np.diff(u) >= 0)  # uPlot's x values ascend
    assert tuple(chart.scales["y"]["range"]) == (np.nanmin(line), np.nanmax(line))
    assert f"u_upper = {ref.u_upper:.4g}" in box_view.sweep_text.content


def test_the_slider_switches_between_the_family(box_view: Viewer) -> None:
    fam = engine.family(FamilyRequest(problem=box_problem(), levels=[1.0]))
    assert box_view.levels == LEVELS
    box_view.slider.value = 1.0  # runs the slider's callback, as the browser does
    try:
        rep = fam.reproductions[0]
        assert box_view.reproduction.objective == pytest.approx(rep.objective, rel=1e-9)
        marks = box_view.handles["/critical"].points
        np.testing.assert_allclose(
            marks[:, :2], np.asarray(rep.reproduction)[box_view.critical_nodes(rep)], atol=1e-6
        )
        assert "σ_s = 1" in box_view._summary.content
    finally:
        box_view.slider.value = 0.5


def test_three_d_balls_and_a_file_with_its_reproduction(tmp_path: Path) -> None:
    problem = helix_problem()
    rep = engine.solve(problem)
    path = tmp_path / "both.json"
    path.write_text(json.dumps({"problem": problem.model_dump(), "reproduction": rep.model_dump()}))
    scene = load(path)
    assert not scene.solved_here
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)  # its own scene
    try:
        view = Viewer(server, scene)
    finally:
        server.stop()
    via = view.handles["/constraints/via"]
    assert via.vertices.shape == (6, 3) and via.faces.shape == (8, 3)  # an octahedron
    goal = view.handles["/constraints/goal"]
    assert goal.vertices.shape == (8, 3)  # L-inf: a cube
    nodes = view.handles["/reproduction/nodes"].points
    free = view.handles["/reproduction/nodes_free"].points
    assert len(nodes) + len(free) == 25
    assert not hasattr(view, "slider")  # no obstacles, no family


def test_octahedron_faces_point_outward() -> None:
    v, f = ball_mesh(1.0, [0, 1, 2])
    for face in f:
        a, b, c = v[face]
        normal = np.cross(b - a, c - a)
        assert normal @ (a + b + c) > 0


def test_the_arm_is_drawn_from_its_urdf_kinematics(server: viser.ViserServer) -> None:
    from springline.bridge.model import RobotModel
    from springline.viewer.robot import draw_robot

    model = RobotModel("jaco2")
    handles = draw_robot(server, "jaco2")
    joints = [k for k in handles if "/joint_" in k]
    assert len(joints) == model.nq
    links = handles["/robot/jaco2/links"].points
    assert links.shape == (model.nq + 1, 2, 3)  # base -> joint 1 -> ... -> tool
    np.testing.assert_allclose(links[-1, 1], model.fk_position(model.rest), atol=1e-6)
    np.testing.assert_allclose(handles["/robot/jaco2/tool"].position, links[-1, 1], atol=1e-6)


def test_the_labels_checkbox_hides_and_shows_the_constraint_labels(box_view: Viewer) -> None:
    labels = [h for k, h in box_view.handles.items() if k.startswith("/constraint_labels/")]
    assert box_view.labels_box.value and all(h.visible for h in labels)  # 3 constraints
    box_view.labels_box.value = False  # runs the checkbox's callback, as a click does
    try:
        assert not any(h.visible for h in labels)
    finally:
        box_view.labels_box.value = True


def test_a_click_on_a_ball_shows_its_id_dual_and_confidence(box_view: Viewer) -> None:
    """viser reports clicks on meshes (no hover): every ball listens, and a click puts the
    constraint's numbers in the panel, shows its label and picks it for p*(u)."""
    rep = box_view.reproduction
    results = {c.id: c for c in rep.constraints if c.kind == "point"}
    for c in box_problem().constraints:
        assert box_view.handles[f"/constraints/{c.id}"]._impl.click_cb, c.id
    box_view.labels_box.value = False
    text = box_view.select("via")
    assert text == box_view.selected.content
    assert f"λ = {results['via'].dual:.4g}" in text
    assert f"σ = {results['via'].confidence:.3f}" in text
    assert box_view.handles["/constraint_labels/via"].visible
    assert not box_view.handles["/constraint_labels/goal"].visible
    assert box_view.dropdown.value == "via"
    box_view.labels_box.value = True


def test_the_confidence_scale_is_matplotlibs_viridis() -> None:
    """The viewer looks colours up in its own copy of viridis (matplotlib costs ~0.8 s at
    start): every confidence gets the colour matplotlib's colormap gives it."""
    from matplotlib import colormaps

    conf = np.r_[np.linspace(0.0, 1.0, 4001), -0.5, 1.5]
    expected = (colormaps["viridis"](np.clip(conf, 0, 1))[:, :3] * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(figures.confidence_colours(conf), expected)
    assert np.all(figures.confidence_colours(np.array([np.nan])) == figures.FREE)


def test_the_first_part_needs_no_solve_and_finish_draws_the_rest(
    server: viser.ViserServer,
) -> None:
    """`Viewer(server, problem)` draws the demonstrations, obstacles and grey constraint
    balls (ids only) before any reproduction exists; `finish` draws the reproduction in
    the same places a whole Scene gets it, and adds the family's slider."""
    from springline.viewer.solving import compute

    problem = box_problem()
    view = Viewer(server, problem, title="two steps")
    assert {"/demonstrations/0", "/obstacles/box", "/constraints/via"} <= set(view.handles)
    assert "/reproduction/nodes" not in view.handles and not hasattr(view, "slider")
    assert view.handles["/constraint_labels/via"].text == "via"
    np.testing.assert_array_equal(view.handles["/constraints/via"].color, figures.FREE)
    family = compute(problem, None, LEVELS)
    assert sorted(family) == LEVELS
    view.finish(family)
    rep = engine.solve(problem)
    np.testing.assert_allclose(
        view.handles["/critical"].points[:, :2],
        np.asarray(rep.reproduction)[view.critical_nodes(rep)],
        atol=1e-6,
    )
    assert "λ=" in view.handles["/constraint_labels/via"].text
    assert view.levels == LEVELS and view.dropdown.value == "via"
