"""The Jaco2 model: URDF structure, limits, and forward kinematics against the real robot."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from springline.bridge.model import RobotModel, quaternion_xyzw, rotation_from_xyzw, urdf_text


def test_every_arm_joint_is_a_plain_revolute_joint() -> None:
    root = ET.fromstring(urdf_text("jaco2"))
    moving = [j for j in root.iter("joint") if j.get("type") != "fixed"]
    assert [j.get("type") for j in moving] == ["revolute"] * 7
    for j in moving:
        limit = j.find("limit")
        assert limit is not None and float(limit.get("lower")) < float(limit.get("upper"))
    model = RobotModel("jaco2")
    assert model.nq == model.model.nv == 7
    assert model.joint_names == [f"j2s7s300_joint_{i}" for i in range(1, 8)]


def test_limits_follow_kinova() -> None:
    lim = RobotModel("jaco2").limits
    np.testing.assert_allclose(lim.velocity, [0.6283] * 4 + [0.8378] * 3)
    np.testing.assert_allclose(np.degrees(lim.lower[[1, 3, 5]]), [47, 30, 65])
    np.testing.assert_allclose(np.degrees(lim.upper[[1, 3, 5]]), [313, 330, 295])
    assert np.all(lim.acceleration > 0) and np.all(lim.jerk > 0)
    half = lim.scaled(0.5)
    np.testing.assert_allclose(half.velocity, lim.velocity / 2)


def test_candle_pose_is_straight_up_with_kinova_lateral_offset() -> None:
    p = RobotModel("jaco2").fk_position(np.full(7, np.pi))
    np.testing.assert_allclose(p, [0.0, -0.0098, 1.2603], atol=1e-9)


def test_fk_reproduces_the_robots_recorded_tool_positions(recordings) -> None:
    model = RobotModel("jaco2")
    errors = np.concatenate(
        [np.linalg.norm(model.fk_path(r.joints) - r.positions, axis=1) for r in recordings]
    )
    assert errors.size == 659
    assert errors.mean() <= 1e-3, f"mean FK error {errors.mean() * 1e3:.3f} mm"
    assert errors.max() <= 2e-3, f"max FK error {errors.max() * 1e3:.3f} mm"


def test_quaternions_round_trip() -> None:
    model = RobotModel("jaco2")
    r = model.fk(model.rest).rotation
    q = quaternion_xyzw(r)
    assert abs(np.linalg.norm(q) - 1) < 1e-12
    np.testing.assert_allclose(rotation_from_xyzw(q), r, atol=1e-12)
