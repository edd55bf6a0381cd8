"""Path IK: recorded Cartesian paths reproduced, limits kept, refusals with their index."""

from __future__ import annotations

import numpy as np
import pytest

from springline.bridge.ik import IKError, IKOptions, solve_path
from springline.bridge.model import RobotModel


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel("jaco2")


def test_ik_of_recorded_paths_then_fk_reproduces_them(model, recordings) -> None:
    for rec in recordings:
        result = solve_path(model, rec.positions, rec.joints[0])
        back = model.fk_path(result.joint_path)
        err = np.linalg.norm(back - rec.positions, axis=1)
        assert err.max() <= 1e-3, f"{rec.name}: {err.max() * 1e3:.3f} mm"
        np.testing.assert_allclose(result.position_residuals, err, atol=1e-9)
        assert all(model.within_limits(q) for q in result.joint_path)
        assert np.max(np.abs(np.diff(result.joint_path, axis=0))) <= IKOptions().max_joint_step


def test_ik_with_orientation_per_node(model, recordings) -> None:
    rec = recordings[1]
    poses = [model.fk(q) for q in rec.joints[::2]]
    targets = np.array([p.translation for p in poses])
    rotations = np.array([p.rotation for p in poses])
    result = solve_path(model, targets, rec.joints[0], rotations)
    for q, p in zip(result.joint_path, poses, strict=True):
        got = model.fk(q)
        assert np.linalg.norm(got.translation - p.translation) <= 1e-4
        angle = np.arccos(np.clip((np.trace(got.rotation.T @ p.rotation) - 1) / 2, -1, 1))
        assert angle <= 1e-3
    assert result.rotation_residuals.max() <= 1e-3


def test_held_orientation_on_a_small_circle(model) -> None:
    start = model.fk(model.rest)
    a = np.linspace(0, 2 * np.pi, 40)
    circle = start.translation + 0.05 * np.stack([np.zeros_like(a), np.sin(a), 1 - np.cos(a)], 1)
    rotations = np.repeat(start.rotation[None], len(a), axis=0)
    result = solve_path(model, circle, model.rest, rotations)
    assert result.max_residual <= 1e-4
    assert result.rotation_residuals.max() <= 1e-3


def test_null_space_steers_toward_rest_without_moving_the_tool(model) -> None:
    start = model.rest + np.array([0.3, 0.0, -0.3, 0.0, 0.3, 0.0, 0.2])
    p = model.fk_position(start)
    path = np.repeat(p[None], 60, axis=0)  # the tool stays put; only the posture may change
    steered = solve_path(model, path, start, options=IKOptions(posture_gain=0.1)).joint_path
    frozen = solve_path(model, path, start, options=IKOptions(posture_gain=0.0)).joint_path
    assert np.linalg.norm(steered[-1] - model.rest) < np.linalg.norm(frozen[-1] - model.rest) - 0.05
    assert np.linalg.norm(model.fk_position(steered[-1]) - p) <= 1e-4


def test_unreachable_waypoint_is_refused_with_its_index(model) -> None:
    p = model.fk_position(model.rest)
    dx = np.array([0.01, 0.0, 0.0])
    path = np.array([p, p + dx, p + 2 * dx, [2.0, 0.0, 0.5]])
    with pytest.raises(IKError) as info:
        solve_path(model, path, model.rest)
    assert info.value.index == 3 and "unreachable" in str(info.value)


def test_joint_jump_is_refused_with_its_index(model) -> None:
    p = model.fk_position(model.rest)
    path = np.array([p, p + np.array([0.0, 0.0, 0.01]), p + np.array([-0.3, 0.3, -0.2])])
    with pytest.raises(IKError) as info:
        solve_path(model, path, model.rest)
    assert info.value.index == 2 and "jump" in info.value.reason


def test_bad_targets_are_refused(model) -> None:
    with pytest.raises(ValueError):
        solve_path(model, np.zeros((3, 2)), model.rest)


def test_null_space_part_is_the_exact_projection() -> None:
    from springline.bridge.ik import null_space_part

    rng = np.random.default_rng(4)
    for rank in (3, 2):
        J = rng.normal(size=(3, 7))
        if rank == 2:
            J[2] = J[0] + J[1]  # rank deficient: the solve is singular, pinv takes over
        x = rng.normal(size=7)
        np.testing.assert_allclose(null_space_part(J, x), np.linalg.pinv(J) @ J @ x, atol=1e-9)
        np.testing.assert_allclose(J @ (x - null_space_part(J, x)), 0, atol=1e-9)
