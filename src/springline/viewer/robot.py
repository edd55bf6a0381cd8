"""The arm drawn from its URDF kinematics (Pinocchio): joint origins as spheres joined by
a thick line, the tool frame as a small triad. The shipped URDF has no meshes to show, so
links are these simple shapes; metres, robot base frame, like the reproduction."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import viser

from springline.bridge.model import RobotModel

LINK_COLOUR = (70, 110, 170)


def joint_points(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Origins of every joint, then the tool frame, at configuration `q` (nq + 1, 3)."""
    pin.forwardKinematics(model.model, model.data, np.asarray(q, dtype=float))
    pin.updateFramePlacements(model.model, model.data)
    joints = [model.data.oMi[i].translation.copy() for i in range(1, model.model.njoints)]
    return np.array([*joints, model.data.oMf[model.tool_id].translation.copy()])


def draw_robot(
    server: viser.ViserServer, name: str, q: np.ndarray | None = None
) -> dict[str, viser.SceneNodeHandle]:
    """Draw robot `name` at `q` (its rest posture by default); return the handles by name."""
    model = RobotModel(name)
    q = model.rest if q is None else np.asarray(q, dtype=float)
    pts = np.vstack([np.zeros(3), joint_points(model, q)])  # from the base origin
    handles: dict[str, viser.SceneNodeHandle] = {
        f"/robot/{name}/links": server.scene.add_line_segments(
            f"/robot/{name}/links",
            np.stack([pts[:-1], pts[1:]], axis=1),
            LINK_COLOUR,
            thickness=0.03,
        )
    }
    for i, p in enumerate(pts[1:-1]):
        key = f"/robot/{name}/joint_{i + 1}"
        handles[key] = server.scene.add_icosphere(
            key, radius=0.03, color=LINK_COLOUR, position=tuple(p), subdivisions=2
        )
    tool = model.fk(q)
    key = f"/robot/{name}/tool"
    handles[key] = server.scene.add_frame(
        key,
        wxyz=tuple(pin.Quaternion(tool.rotation).coeffs()[[3, 0, 1, 2]]),
        position=tuple(tool.translation),
        axes_length=0.06,
        axes_radius=0.004,
    )
    return handles
