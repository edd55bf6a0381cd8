"""The viser scene and GUI of `springline view`.

`Viewer` draws one Problem and its Reproduction on a `viser.ViserServer`: demonstrations
as grey lines, the reproduction with every node coloured by its confidence, each point
constraint as its ball with a label (id, dual, confidence), obstacles with the critical
nodes marked; its GUI panel sweeps p*(u) of a chosen constraint on demand and switches
between the family's reproductions over the obstacle confidence.

It can be built in two steps, so that a page sees the scene's first part while the solve
runs: `Viewer(server, problem)` draws what needs no solve (demonstrations, obstacles,
constraint balls, the panel), `finish(family)` the rest.
"""

from __future__ import annotations

import re
import threading

import numpy as np
import viser

from springline.schemas import (
    BoxObstacle,
    ConstraintResult,
    Problem,
    Reproduction,
    SensitivityRequest,
    SensitivityResult,
)

from . import figures
from .geometry import (
    ball_mesh,
    constraint_center,
    demo_s,
    embedding,
    node_s,
    obstacle_box,
    polyline_segments,
    scene_scale,
)
from .load import Scene
from .solving import family_of

DEMO_COLOUR = (90, 90, 90)
OBSTACLE_COLOUR = (150, 150, 160)
CRITICAL_COLOUR = (230, 40, 40)
LABELS_MAX = 12
"""More point constraints than this: their labels start hidden (a checkbox shows them)."""


def _safe(name: str) -> str:
    """A constraint or obstacle id as one scene-tree name component."""
    return re.sub(r"[^A-Za-z0-9_.:-]", "_", name) or "_"


class Viewer:
    """One Problem and its Reproduction on a viser server (scene and GUI panel).

    `handles` maps scene names to viser's own handles (tests read them); `family` maps
    each obstacle confidence level to its reproduction.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        scene: Scene | Problem,
        levels: list[float] | None = None,
        *,
        title: str = "",
        solved_here: bool = True,
    ) -> None:
        """A Scene is drawn whole (its family at `levels` computed here); a Problem only
        as far as it needs no solve (`solved_here` says where its reproduction will come
        from): `finish` draws the rest."""
        self.server = server
        self.problem: Problem = scene if isinstance(scene, Problem) else scene.problem
        self.emb = embedding(self.problem)
        self.handles: dict[str, viser.SceneNodeHandle] = {}
        self.level = self.problem.obstacle_confidence
        self.family: dict[float, Reproduction] = {}
        self.levels: list[float] = []
        self.sweep: SensitivityResult | None = None
        self.sweep_plot: viser.GuiUplotHandle | None = None
        self.selected_id: str | None = None
        self._lock = threading.Lock()
        demo_points = np.vstack(
            [
                self.emb.rows(np.asarray(d.points), demo_s(d.times, len(d.points)))
                for d in self.problem.demonstrations
            ]
        )
        self.scale = scene_scale(demo_points)
        self.extent = np.array([demo_points.min(axis=0), demo_points.max(axis=0)])
        if self.problem.dim <= 2:
            self.extent[:, 2] = [-0.05 * self.scale, 0.05 * self.scale]
        self._camera(demo_points)
        self._draw_demonstrations()
        self._draw_obstacles()
        self._build_gui(title, solved_here if isinstance(scene, Problem) else scene.solved_here)
        if isinstance(scene, Scene):
            self.finish(family_of(self.problem, scene.reproduction, levels or []))
        else:
            self._draw_constraints(None)  # grey, ids only: coloured by `finish`

    def finish(self, family: dict[float, Reproduction]) -> None:
        """Draw the reproduction at the problem's own level and add the family's slider;
        `family` maps levels to reproductions and holds the problem's own level."""
        self.family = dict(family)
        self.levels = sorted(self.family)
        if hasattr(self, "dropdown"):
            self.dropdown.value = self._most_binding() or self.dropdown.value
        with self._level_folder:
            if len(self.levels) > 1:
                self.slider = self._level_slider()

                @self.slider.on_update
                def _(_event: object) -> None:
                    self.show(self.level_of(self.slider.value))
            else:
                why = "no obstacles" if not self.problem.obstacles else "one level"
                self.server.gui.add_markdown(f"_{why}: σ_s = {self.level:g}_")
        self.show(self.level)

    # -- data -------------------------------------------------------------------------

    @property
    def reproduction(self) -> Reproduction:
        """The reproduction shown now (at `level`)."""
        return self.family[self.level]

    def problem_at(self, level: float) -> Problem:
        """The problem at obstacle confidence `level`."""
        return self.problem.model_copy(update={"obstacle_confidence": level})

    # -- static scene -----------------------------------------------------------------

    def _camera(self, pts: np.ndarray) -> None:
        centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
        cam = self.server.initial_camera
        if self.problem.dim <= 2:
            # Look straight down on the z = 0 plane, the scene left of the GUI panel.
            centre = centre + np.array([0.22, 0.0, 0.0]) * self.scale
            self.server.scene.set_up_direction("+y")
            cam.position = tuple(centre + np.array([0.0, -0.02, 0.95]) * self.scale)
            cam.up = (0.0, 1.0, 0.0)
        else:
            self.server.scene.set_up_direction("+z")
            cam.position = tuple(centre + np.array([1.1, -1.1, 0.9]) * self.scale)
            cam.up = (0.0, 0.0, 1.0)
        cam.look_at = tuple(centre)

    def _add(self, name: str, handle: viser.SceneNodeHandle) -> None:
        self.handles[name] = handle

    def _draw_demonstrations(self) -> None:
        for k, d in enumerate(self.problem.demonstrations):
            pts = self.emb.rows(np.asarray(d.points), demo_s(d.times, len(d.points)))
            name = f"/demonstrations/{k}"
            self._add(
                name,
                self.server.scene.add_line_segments(
                    name,
                    polyline_segments(pts),
                    DEMO_COLOUR,
                    thickness=2.0,
                    thickness_units="screen",
                ),
            )

    def _draw_obstacles(self) -> None:
        for o in self.problem.obstacles:
            centre, size = obstacle_box(self.emb, self.problem, o, self.extent)
            name = f"/obstacles/{_safe(o.id)}"
            if isinstance(o, BoxObstacle) or self.problem.dim == 1:
                handle = self.server.scene.add_box(
                    name,
                    color=OBSTACLE_COLOUR,
                    dimensions=tuple(np.maximum(size, 1e-6)),
                    position=tuple(centre),
                    opacity=0.45,
                )
            else:
                handle = self.server.scene.add_icosphere(
                    name,
                    radius=o.radius,
                    color=OBSTACLE_COLOUR,
                    position=tuple(centre),
                    opacity=0.45,
                    scale=tuple(np.where(size > 0, 1.0, 1e-3)),
                )
            self._add(name, handle)
            label = f"/obstacle_labels/{_safe(o.id)}"
            self._add(
                label,
                self.server.scene.add_label(
                    label, f"obstacle {o.id}", position=tuple(centre), anchor="center-center"
                ),
            )

    # -- what depends on the reproduction ---------------------------------------------

    def show(self, level: float) -> None:
        """Draw the family's reproduction at obstacle confidence `level`."""
        with self._lock:
            self.level = level
            rep = self.reproduction
            self._draw_reproduction(rep)
            self._draw_constraints(rep)
            self._draw_critical(rep)
            self._summary.content = self._summary_text(rep)
            self._table.content = self._table_text(rep)
            if self.selected_id is not None:  # its dual and confidence at this level
                self.select(self.selected_id, pick=False)

    def node_points(self, rep: Reproduction) -> np.ndarray:
        """Scene positions of the reproduction's nodes (N, 3)."""
        return self.emb.rows(np.asarray(rep.reproduction), node_s(self.problem))

    def _draw_reproduction(self, rep: Reproduction) -> None:
        pts = self.node_points(rep)
        conf = figures.node_confidence(rep, len(pts))
        colours = figures.confidence_colours(conf)
        seg_colours = np.stack([colours[:-1], colours[1:]], axis=1)
        self._add(
            "/reproduction/line",
            self.server.scene.add_line_segments(
                "/reproduction/line",
                polyline_segments(pts),
                seg_colours,
                thickness=4.0,
                thickness_units="screen",
            ),
        )
        size = np.where(np.isnan(conf), 0.012, 0.024) * self.scale
        # Two clouds: the nodes no constraint shapes (small, grey) and the others.
        free = np.isnan(conf)
        for name, mask, s in (
            ("/reproduction/nodes_free", free, float(size.min())),
            ("/reproduction/nodes", ~free, float(size.max())),
        ):
            chosen = pts[mask] if mask.any() else pts[:0]
            self._add(
                name,
                self.server.scene.add_point_cloud(
                    name,
                    chosen,
                    colours[mask] if mask.any() else np.zeros((0, 3), dtype=np.uint8),
                    point_size=s,
                    point_shape="circle",
                    point_shading="flat",
                    precision="float32",
                    visible=bool(mask.any()),
                ),
            )

    def _point_results(self, rep: Reproduction) -> dict[str, ConstraintResult]:
        return {c.id: c for c in rep.constraints if c.kind == "point"}

    def _draw_constraints(self, rep: Reproduction | None) -> None:
        results = self._point_results(rep) if rep is not None else {}
        for c in self.problem.constraints:
            res = results.get(c.id)
            dims = c.dims if c.dims is not None else list(range(self.problem.dim))
            axes = self.emb.axes(dims)
            radius = c.radius + c.perturbation
            shown = max(radius, 0.01 * self.scale)
            vertices, faces = ball_mesh(shown, axes or [0], c.norm)
            centre = constraint_center(self.emb, self.problem, c)
            conf = res.confidence if res is not None and res.active else None
            colour = figures.confidence_colours(np.array([np.nan if conf is None else conf]))[0]
            name = f"/constraints/{_safe(c.id)}"
            mesh = self.server.scene.add_mesh_simple(
                name,
                vertices,
                faces,
                color=tuple(int(v) for v in colour),
                opacity=0.55,
                side="double",
                flat_shading=True,
                position=tuple(centre),
            )
            mesh.on_click(lambda _event, cid=c.id: self.select(cid))
            self._add(name, mesh)
            label = f"/constraint_labels/{_safe(c.id)}"
            self._add(
                label,
                self.server.scene.add_label(
                    label,
                    self.constraint_text(c.id, res, radius),
                    position=tuple(centre + np.array([1, 1, 0]) * 0.7 * shown),
                    anchor="bottom-left",
                    visible=self.labels_box.value,
                ),
            )

    def select(self, cid: str, pick: bool = True) -> str:
        """What a click on constraint `cid`'s ball does (viser has clicks, not hovers): its
        id, dual, u_upper and confidence in the panel, its label shown, and (`pick`) the
        p*(u) panel set to it."""
        c = next(c for c in self.problem.constraints if c.id == cid)
        res = self._point_results(self.reproduction).get(cid) if self.family else None
        text = f"**{cid}** (node {c.node}): " + (
            "no result"
            if res is None
            else f"λ = {res.dual:.4g}, u_upper = "
            f"{'–' if res.u_upper is None else f'{res.u_upper:.4g}'}, σ = "
            f"{'–' if res.confidence is None else f'{res.confidence:.3f}'}"
            + ("" if res.active else " (inactive)")
        )
        self.selected.content = text
        self.selected_id = cid
        self.handles[f"/constraint_labels/{_safe(cid)}"].visible = True
        if pick and hasattr(self, "dropdown"):
            self.dropdown.value = cid
        return text

    @staticmethod
    def constraint_text(cid: str, res: ConstraintResult | None, radius: float) -> str:
        """The label of a point constraint: id, dual, confidence (and a pinned ball)."""
        if res is None:
            return cid
        conf = "–" if res.confidence is None else f"{res.confidence:.2f}"
        pinned = " (pinned)" if radius == 0 else ""
        return f"{cid}{pinned}  λ={res.dual:.4g}  σ={conf}"

    def critical_nodes(self, rep: Reproduction) -> list[int]:
        """Node indices of the critical obstacle constraints (sorted, distinct)."""
        return sorted({c.node for c in rep.constraints if c.kind == "obstacle" and c.critical})

    def _draw_critical(self, rep: Reproduction) -> None:
        nodes = self.critical_nodes(rep)
        pts = self.node_points(rep)[nodes] if nodes else np.zeros((0, 3))
        # Slightly behind the nodes (the camera of a 2-D view looks down -z).
        offset = np.array([0.0, 0.0, -0.002 * self.scale])
        self._add(
            "/critical",
            self.server.scene.add_point_cloud(
                "/critical",
                pts + offset,
                CRITICAL_COLOUR,
                point_size=0.045 * self.scale,
                point_shape="circle",
                point_shading="flat",
                precision="float32",
                visible=bool(nodes),
            ),
        )

    # -- GUI --------------------------------------------------------------------------

    def _build_gui(self, title: str, solved_here: bool) -> None:
        gui = self.server.gui
        source = "solved by the viewer" if solved_here else "reproduction from the file"
        gui.add_markdown(f"**Springline** {title}  \n_{source}_")
        self._summary = gui.add_markdown("_solving…_" if solved_here else "")
        gui.add_html(figures.colour_bar_html())
        self.selected = gui.add_markdown("_click a constraint's ball: its id, dual, confidence_")
        self.labels_box = gui.add_checkbox(
            "constraint labels", initial_value=len(self.problem.constraints) <= LABELS_MAX
        )

        @self.labels_box.on_update
        def _(_event: object) -> None:
            for name, handle in self.handles.items():
                if name.startswith("/constraint_labels/"):
                    handle.visible = self.labels_box.value

        point_ids = [c.id for c in self.problem.constraints]
        with gui.add_folder("Perturbation p*(u)") as self._sweep_folder:
            if point_ids:
                self.dropdown = gui.add_dropdown("constraint", point_ids)
                self.sweep_button = gui.add_button("Compute p*(u)")
                self.sweep_text = gui.add_markdown("")

                @self.sweep_button.on_click
                def _(_event: object) -> None:
                    from springline.engine import EngineError

                    self.sweep_button.disabled = True
                    try:
                        self.compute_sweep(self.dropdown.value)
                    except EngineError as exc:  # e.g. infeasible at u = -radius
                        self.sweep_text.content = f"**refused:** {exc}"
                    finally:
                        self.sweep_button.disabled = False
            else:
                gui.add_markdown("_no point constraints_")
        self._level_folder = gui.add_folder("Obstacle confidence σ_s")  # filled by `finish`
        with gui.add_folder("Constraints", expand_by_default=False):
            self._table = gui.add_markdown("")

    def _uniform_levels(self) -> bool:
        steps = np.diff(self.levels)
        return bool(np.allclose(steps, steps[0], atol=1e-9))

    def _level_slider(self) -> viser.GuiSliderHandle:
        """A slider over the family's levels: over σ_s itself when they are evenly spaced,
        else over their index (marks name the levels)."""
        gui = self.server.gui
        if self._uniform_levels():
            lo, hi = self.levels[0], self.levels[-1]
            step = float(self.levels[1] - lo)
            return gui.add_slider(
                "σ_s", lo, hi, step, self.level, marks=tuple((v, f"{v:g}") for v in self.levels)
            )
        return gui.add_slider(
            "level",
            0,
            len(self.levels) - 1,
            1,
            self.levels.index(self.level),
            marks=tuple((i, f"{v:g}") for i, v in enumerate(self.levels)),
        )

    def level_of(self, value: float) -> float:
        """The family level a slider value stands for (the nearest level)."""
        if not self._uniform_levels():
            return self.levels[round(value)]
        return min(self.levels, key=lambda v: abs(v - value))

    def _most_binding(self) -> str | None:
        point = [c for c in self._point_results(self.reproduction).values() if c.active]
        unique = [c for c in point if c.dual_unique] or point
        return max(unique, key=lambda c: c.dual).id if unique else None

    def compute_sweep(self, constraint: str, samples: int = 60) -> SensitivityResult:
        """Sweep p*(u) of `constraint` at the shown level and show it in the panel."""
        from springline import engine

        self.sweep_text.content = f"_computing p*(u) of {constraint!r}…_"
        sweep = engine.sensitivity(
            SensitivityRequest(
                problem=self.problem_at(self.level),
                constraint=constraint,
                samples=samples,
                reproductions=False,
            )
        )
        self.sweep = sweep
        data, series, y_range = figures.sweep_chart(sweep)
        scales = {"x": {"time": False}, "y": {"auto": False, "range": y_range}}
        if self.sweep_plot is None:
            with self._sweep_folder:
                self.sweep_plot = self.server.gui.add_uplot(
                    data,
                    series,
                    aspect=1.3,
                    scales=scales,
                    axes=({"label": "perturbation u"}, {"label": "p*(u)"}),
                )
        else:
            self.sweep_plot.data, self.sweep_plot.series = data, series
            self.sweep_plot.scales = scales
        upper = "–" if sweep.u_upper is None else f"{sweep.u_upper:.4g}"
        self.sweep_text.content = (
            f"`{constraint}` at σ_s = {self.level:g}: λ = {sweep.dual0:.4g}, "
            f"p*(u₀) = {sweep.objective0:.4g}, u_upper = {upper}"
        )
        return sweep

    def _summary_text(self, rep: Reproduction) -> str:
        p = self.problem
        conf = "–" if rep.confidence is None else f"{rep.confidence:.3f}"
        clear = "–" if rep.clearance is None else f"{rep.clearance:.4g}"
        lines = [
            f"{p.n_nodes} nodes, d = {p.dim}, {len(p.constraints)} point constraints, "
            f"{len(p.obstacles)} obstacles",
            f"p* = {rep.objective:.6g}; confidence {conf}; clearance {clear}",
        ]
        if p.obstacles:
            lines.append(
                f"σ_s = {self.level:g}: {len(self.critical_nodes(rep))} critical nodes (red)"
            )
        return "  \n".join(lines)

    def _table_text(self, rep: Reproduction) -> str:
        rows = ["| id | node | λ | u_upper | σ |", "|---|---|---|---|---|"]
        for c in self._point_results(rep).values():
            upper = "–" if c.u_upper is None else f"{c.u_upper:.4g}"
            conf = "–" if c.confidence is None else f"{c.confidence:.3f}"
            rows.append(f"| {c.id} | {c.node} | {c.dual:.4g} | {upper} | {conf} |")
        return "\n".join(rows)
