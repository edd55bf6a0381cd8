"""Forward kinematics of many configurations at once (numpy), for checking sampled motion.

Pinocchio answers one configuration per call (~5 us from Python with the call overhead); a
plan is checked at 1 kHz, tens of thousands of samples. The chain here is read from the same
Pinocchio model (joint placements, the tool frame's placement), so both agree to rounding;
a test compares them on random configurations.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


class BatchFK:
    """Tool poses of a serial chain of revolute-z joints, vectorised over configurations."""

    def __init__(self, model: pin.Model, tool_id: int) -> None:
        for i in range(1, model.njoints):
            if model.joints[i].shortname() != "JointModelRZ" or model.parents[i] != i - 1:
                raise ValueError("BatchFK needs a serial chain of revolute-z joints")
        placements = [model.jointPlacements[i] for i in range(1, model.njoints)]
        self.rotations = np.array([p.rotation for p in placements])
        self.translations = np.array([p.translation for p in placements])
        frame = model.frames[tool_id]
        if frame.parentJoint != model.njoints - 1:
            raise ValueError("the tool frame must hang from the last joint")
        self.tool_rotation = np.array(frame.placement.rotation)
        self.tool_translation = np.array(frame.placement.translation)

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool positions (m, 3) and rotations (m, 3, 3) of configurations `q` (m, n_joints)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        m = len(q)
        # Rows of all rotations stacked, (3m, 3): one BLAS product per fixed placement.
        rot = np.tile(np.eye(3), (m, 1))
        pos = np.zeros((m, 3))
        c, s = np.cos(q).repeat(3, axis=0), np.sin(q).repeat(3, axis=0)
        for j in range(q.shape[1]):
            pos += (rot @ self.translations[j]).reshape(m, 3)
            rot = rot @ self.rotations[j]
            # rot @ Rz(q_j): only the first two columns change.
            c0, c1 = rot[:, 0].copy(), rot[:, 1]
            cj, sj = c[:, j], s[:, j]
            rot[:, 0] = c0 * cj + c1 * sj
            rot[:, 1] = c1 * cj - c0 * sj
        pos += (rot @ self.tool_translation).reshape(m, 3)
        rot = rot @ self.tool_rotation
        return pos, rot.reshape(m, 3, 3)


def rotation_angles(r: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Angle (rad) between rotations `r` (m, 3, 3) and `target` (3, 3) or (m, 3, 3)."""
    rel = np.einsum("...ji,...jk->...ik", np.broadcast_to(target, r.shape), r)
    trace = np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    # arccos loses precision near 0: use the antisymmetric part for small angles.
    skew = np.stack(
        [
            rel[..., 2, 1] - rel[..., 1, 2],
            rel[..., 0, 2] - rel[..., 2, 0],
            rel[..., 1, 0] - rel[..., 0, 1],
        ],
        axis=-1,
    )
    return np.arctan2(0.5 * np.linalg.norm(skew, axis=-1), trace)
