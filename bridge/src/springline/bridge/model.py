"""The robot model: a Pinocchio kinematic model loaded from the shipped URDF, with its limits.

One `RobotModel` per robot name. Positions and velocity limits come from the URDF; acceleration
and jerk limits are not published by Kinova, so conservative values are set here (ROBOTICS.md
5.1: to be validated on hardware). Everything is SI: radians, metres, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib.resources import files

import numpy as np
import pinocchio as pin

ROBOTS: dict[str, dict[str, object]] = {
    "jaco2": {
        "urdf": "j2s7s300.urdf",
        "tool_frame": "j2s7s300_end_effector",
        # rad/s^2 and rad/s^3: big actuators (joints 1-4), small actuators (joints 5-7).
        "acceleration": [1.0, 1.0, 1.0, 1.0, 1.5, 1.5, 1.5],
        "jerk": [5.0, 5.0, 5.0, 5.0, 8.0, 8.0, 8.0],
        # A comfortable, well-conditioned posture near the middle of the recorded workspace:
        # the IK steers the redundant degree of freedom toward it and the mock robot starts there.
        "rest": [3.3, 2.6, 3.6, 4.8, 3.3, 3.5, 3.14],
    }
}
"""Supported robots: URDF file, tool frame, limits the URDF does not carry, rest posture."""


@dataclass(frozen=True)
class Limits:
    """Per-joint limits, each an array of shape (n_joints,), in SI units."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def scaled(self, speed_scale: float) -> Limits:
        """The same limits with velocity, acceleration and jerk multiplied by `speed_scale`."""
        if not 0.0 < speed_scale <= 1.0:
            raise ValueError(f"speed_scale must be in (0, 1], got {speed_scale}")
        s = float(speed_scale)
        return Limits(
            self.lower, self.upper, self.velocity * s, self.acceleration * s, self.jerk * s
        )


class RobotModel:
    """A serial arm: Pinocchio model and data, joint names, limits, tool frame, rest posture.

    Not thread-safe (it owns one `pinocchio.Data`); give each thread its own instance.
    """

    def __init__(self, name: str) -> None:
        if name not in ROBOTS:
            raise ValueError(f"unknown robot {name!r}; known: {', '.join(sorted(ROBOTS))}")
        spec = ROBOTS[name]
        self.name = name
        self.urdf_text = urdf_text(name)
        self.model = pin.buildModelFromXML(self.urdf_text)
        self.data = self.model.createData()
        if self.model.nq != self.model.nv:
            raise ValueError("every joint must be a plain revolute joint (nq == nv)")
        self.nq: int = self.model.nq
        self.joint_names: list[str] = list(self.model.names)[1:]
        self.tool_frame = str(spec["tool_frame"])
        self.tool_id = self.model.getFrameId(self.tool_frame)
        self.limits = Limits(
            lower=np.array(self.model.lowerPositionLimit, dtype=float),
            upper=np.array(self.model.upperPositionLimit, dtype=float),
            velocity=np.array(self.model.velocityLimit, dtype=float),
            acceleration=np.array(spec["acceleration"], dtype=float),
            jerk=np.array(spec["jerk"], dtype=float),
        )
        self.rest = np.array(spec["rest"], dtype=float)

    def fk(self, q: np.ndarray) -> pin.SE3:
        """Tool pose in the base frame for configuration `q` (shape (n_joints,))."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.tool_id].copy()

    def fk_position(self, q: np.ndarray) -> np.ndarray:
        """Tool position (shape (3,), metres) for configuration `q`."""
        return self.fk(q).translation.copy()

    def fk_path(self, qs: np.ndarray) -> np.ndarray:
        """Tool positions, shape (n, 3), of configurations `qs`, shape (n, n_joints)."""
        return np.array([self.fk_position(q) for q in np.atleast_2d(qs)])

    def within_limits(self, q: np.ndarray, margin: float = 0.0) -> bool:
        """True when every joint of `q` lies inside [lower + margin, upper - margin]."""
        q = np.asarray(q, dtype=float)
        lo, hi = self.limits.lower, self.limits.upper
        return bool(np.all(q >= lo + margin) and np.all(q <= hi - margin))


def urdf_text(name: str) -> str:
    """The URDF text shipped for robot `name`."""
    return files("springline.bridge.robots").joinpath(str(ROBOTS[name]["urdf"])).read_text()


def quaternion_xyzw(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix (ROS ordering)."""
    return np.array(pin.Quaternion(np.asarray(rotation)).coeffs(), dtype=float)


def rotation_from_xyzw(quat: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a quaternion (x, y, z, w); normalised first."""
    x, y, z, w = (float(v) for v in quat)
    qq = pin.Quaternion(w, x, y, z)
    qq.normalize()
    return qq.toRotationMatrix()
