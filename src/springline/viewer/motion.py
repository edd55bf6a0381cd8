"""The arm in motion: drawn at any configuration, with the planned and executed tool paths.

`ArmView` owns its scene nodes and moves them in place (viser sends only the changed
properties), so replay and live view update the same handles at the joint_state rate.
Metres, robot base frame, like the reproduction and the plans.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import viser

from springline.bridge.model import RobotModel

from .robot import LINK_COLOUR, joint_points

PLANNED_COLOUR = (20, 170, 110)
EXECUTED_COLOUR = (240, 140, 20)
TARGET_COLOUR = (60, 60, 60)


def _segments(pts: np.ndarray) -> np.ndarray:
    """Consecutive points as (n - 1, 2, 3) segments; one zero-length segment for < 2 points."""
    pts = np.asarray(pts, dtype=np.float32).reshape(-1, 3)
    if len(pts) < 2:
        pts = np.zeros((2, 3), np.float32) if len(pts) == 0 else np.vstack([pts, pts])
    return np.stack([pts[:-1], pts[1:]], axis=1)


class ArmView:
    """One arm (links as a thick line, joints as spheres, the tool as a triad) and three
    paths: the plan's tool path (blue), the executed one (orange), the requested nodes."""

    def __init__(self, server: viser.ViserServer, robot: str, root: str = "/motion") -> None:
        self.server = server
        self.model = RobotModel(robot)
        self.root = root
        scene = server.scene
        q = self.model.rest
        pts = self._chain(q)
        self.links = scene.add_line_segments(
            f"{root}/arm/links", _segments(pts), LINK_COLOUR, thickness=0.03
        )
        self.joints = [
            scene.add_icosphere(
                f"{root}/arm/joint_{i + 1}",
                radius=0.03,
                color=LINK_COLOUR,
                position=tuple(p),
                subdivisions=2,
            )
            for i, p in enumerate(pts[1:-1])
        ]
        self.tool = scene.add_frame(
            f"{root}/arm/tool", axes_length=0.06, axes_radius=0.004, position=tuple(pts[-1])
        )
        self.planned = scene.add_line_segments(
            f"{root}/planned", _segments([]), PLANNED_COLOUR, thickness=7.0,
            thickness_units="screen", visible=False,
        )  # fmt: skip
        self.executed = scene.add_line_segments(
            f"{root}/executed", _segments([]), EXECUTED_COLOUR, thickness=3.0,
            thickness_units="screen", visible=False,
        )  # fmt: skip
        self.targets = scene.add_point_cloud(
            f"{root}/targets",
            np.zeros((0, 3), np.float32),
            TARGET_COLOUR,
            point_size=0.0025,
            point_shape="circle",
            precision="float32",
            visible=False,
        )
        self.q = q
        self.set_q(q)

    def _chain(self, q: np.ndarray) -> np.ndarray:
        """Base origin, every joint origin, then the tool frame (nq + 2, 3)."""
        return np.vstack([np.zeros(3), joint_points(self.model, q)])

    def tool_path(self, qs: np.ndarray) -> np.ndarray:
        """Tool positions of configurations `qs` (m, nq) -> (m, 3)."""
        qs = np.asarray(qs, dtype=float).reshape(-1, self.model.nq)
        return np.array([self.model.fk_position(q) for q in qs]).reshape(-1, 3)

    def set_q(self, q: np.ndarray) -> None:
        """Put the arm at configuration `q` (rad)."""
        q = np.asarray(q, dtype=float)
        self.q = q
        pts = self._chain(q)
        tool = self.model.fk(q)
        with self.server.atomic():
            self.links.points = _segments(pts)
            for handle, p in zip(self.joints, pts[1:-1], strict=True):
                handle.position = tuple(p)
            self.tool.position = tuple(tool.translation)
            self.tool.wxyz = tuple(pin.Quaternion(tool.rotation).coeffs()[[3, 0, 1, 2]])

    def set_plan(self, joint_path: np.ndarray, reproduction: np.ndarray | None = None) -> None:
        """Show a plan: its tool path (forward kinematics of its nodes) and requested nodes."""
        path = self.tool_path(joint_path)
        with self.server.atomic():
            self.planned.points = _segments(path)
            self.planned.visible = len(path) > 1
            nodes = np.zeros((0, 3)) if reproduction is None else np.asarray(reproduction)
            self.targets.points = nodes.astype(np.float32).reshape(-1, 3)
            self.targets.colors = np.tile(np.array(TARGET_COLOUR, np.uint8), (len(nodes), 1))
            self.targets.visible = len(nodes) > 0

    def set_executed(self, tool_points: np.ndarray) -> None:
        """Show the tool path executed so far (m, 3)."""
        self.executed.points = _segments(tool_points)
        self.executed.visible = len(tool_points) > 1

    def look_at_arm(self, path: np.ndarray | None = None) -> None:
        """Point the initial camera, z up, at the arm (and halfway to `path`'s middle)."""
        centre = np.array([0.0, 0.0, 0.4])
        if path is not None and len(path):
            centre = (centre + np.mean(np.asarray(path).reshape(-1, 3), axis=0)) / 2
        self.server.scene.set_up_direction("+z")
        cam = self.server.initial_camera
        cam.position = tuple(centre + np.array([0.5, -0.5, 0.3]))
        cam.look_at = tuple(centre)
        cam.up = (0.0, 0.0, 1.0)
