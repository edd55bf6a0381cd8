"""Path IK: recorded Cartesian paths reproduced, limits kept, refusals with their index.

Feasible paths are made as FK of smooth random joint paths inside the limits (seeded), so a
solution with small joint steps is known to exist: the IK must find one on every node.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pinocchio as pin
import pytest

from springline.bridge.ik import IKError, IKOptions, joint_step_bound, solve_path
from springline.bridge.model import RobotModel

TIGHT = IKOptions(position_tol=1e-7, rotation_tol=1e-6)
"""The tolerances the planner asks for on densified paths."""

CANDLE = np.full(7, np.pi)
"""All joints at pi: the straight-up pose, a strong singularity."""


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel("jaco2")


def smooth_joint_paths(model: RobotModel, count: int, seed: int) -> list[np.ndarray]:
    """`count` smooth random joint paths of 10-50 nodes inside the limits (0.05 rad margin).

    Two sine harmonics per joint from a uniform start, scaled so the largest joint step per node
    is 0.01-0.1 rad (tool nodes a few mm to a few cm apart); continuous joints start in
    [-pi, 3 pi] so paths do not all crowd their +-2 pi limits.
    """
    rng = np.random.default_rng(seed)
    lo = np.maximum(model.limits.lower + 0.05, -np.pi)
    hi = np.minimum(model.limits.upper - 0.05, 3 * np.pi)
    paths = []
    for _ in range(count):
        n = int(rng.integers(10, 51))
        q0 = rng.uniform(lo, hi)
        t = np.linspace(0.0, 1.0, n)[:, None]
        amp = rng.uniform(-0.8, 0.8, size=(2, model.nq))
        phase = rng.uniform(0.0, 2 * np.pi, size=(2, model.nq))
        wave = amp[0] * (np.sin(np.pi * t + phase[0]) - np.sin(phase[0]))
        wave += amp[1] * (np.sin(2 * np.pi * t + phase[1]) - np.sin(phase[1]))
        wave *= rng.uniform(0.01, 0.1) / np.abs(np.diff(wave, axis=0)).max()
        paths.append(np.clip(q0 + wave, lo, hi))
    return paths


def poses_of(model: RobotModel, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (n, 3) and rotations (n, 3, 3) of joint rows `qs`."""
    poses = [model.fk(q) for q in qs]
    return np.array([p.translation for p in poses]), np.array([p.rotation for p in poses])


def assert_solved(result, opts: IKOptions) -> None:
    """Every node within the tolerances (not merely within the reach thresholds)."""
    assert result.position_residuals.max() <= opts.position_tol
    assert result.rotation_residuals.max() <= opts.rotation_tol


def check_path(model: RobotModel, targets, rotations, q_start, opts: IKOptions):
    """Solve and check residuals, limits and the spacing-scaled jump bound on every node."""
    result = solve_path(model, targets, q_start, rotations, opts)
    assert_solved(result, opts)
    assert all(model.within_limits(q) for q in result.joint_path)
    steps = np.abs(np.diff(result.joint_path, axis=0)).max(axis=1, initial=0.0)
    spacing = np.linalg.norm(np.diff(targets, axis=0), axis=1)
    turns = np.zeros_like(spacing)
    if rotations is not None:
        turns = np.array([np.linalg.norm(pin.log3(a.T @ b)) for a, b in pairwise(rotations)])
    bounds = [joint_step_bound(opts, d, a) for d, a in zip(spacing, turns, strict=True)]
    assert np.all(steps <= bounds)
    if rotations is not None:
        for q, p, r in zip(result.joint_path, targets, rotations, strict=True):
            got = model.fk(q)
            assert np.linalg.norm(got.translation - p) <= 1.01 * opts.position_tol
            assert np.linalg.norm(pin.log3(got.rotation.T @ r)) <= 1.01 * opts.rotation_tol
    return result


@pytest.mark.parametrize("six_d", [True, False], ids=["pose", "position"])
def test_every_feasible_path_is_solved(model, six_d) -> None:
    failures = []
    for k, qs in enumerate(smooth_joint_paths(model, 200, seed=7)):
        targets, rotations = poses_of(model, qs)
        try:
            check_path(model, targets, rotations if six_d else None, qs[0], TIGHT)
        except (IKError, AssertionError) as exc:
            failures.append(f"path {k}: {exc}")
    assert not failures, f"{len(failures)}/200 failed: {failures[:5]}"


def test_path_passing_next_to_joint_2_limit(model) -> None:
    n = 30
    t = np.linspace(0.0, 1.0, n)
    qs = np.repeat(model.rest[None], n, axis=0)
    low = model.limits.lower[1] + 0.01
    qs[:, 1] = model.rest[1] + (low - model.rest[1]) * np.sin(np.pi * t)  # 0.01 rad at t = 0.5
    qs[:, 2] += 0.3 * t
    qs[:, 3] += 0.2 * np.sin(np.pi * t)
    targets, rotations = poses_of(model, qs)
    check_path(model, targets, rotations, qs[0], TIGHT)
    check_path(model, targets, None, qs[0], TIGHT)


@pytest.mark.parametrize("six_d", [True, False], ids=["pose", "position"])
def test_paths_out_of_the_straight_up_pose(model, six_d) -> None:
    rng = np.random.default_rng(2)
    p0 = model.fk_position(CANDLE)
    for _ in range(10):
        v = rng.normal(size=7)
        s = 0.05
        for _ in range(30):  # scale the joint direction so the tool ends 5 cm from the candle
            s *= 0.05 / np.linalg.norm(model.fk_position(CANDLE + s * v) - p0)
        qs = CANDLE + np.linspace(0.0, s, 11)[:, None] * v
        targets, rotations = poses_of(model, qs)
        rot = rotations if six_d else None
        check_path(model, targets, rot, CANDLE, TIGHT)  # from the candle outward
        back = None if rot is None else rot[::-1]
        check_path(model, targets[::-1], back, CANDLE, TIGHT)  # first node 5 cm out


def test_ik_of_recorded_paths_then_fk_reproduces_them(model, recordings) -> None:
    for rec in recordings:
        result = solve_path(model, rec.positions, rec.joints[0])
        back = model.fk_path(result.joint_path)
        err = np.linalg.norm(back - rec.positions, axis=1)
        assert err.max() <= 1e-3, f"{rec.name}: {err.max() * 1e3:.3f} mm"
        np.testing.assert_allclose(result.position_residuals, err, atol=1e-9)
        assert all(model.within_limits(q) for q in result.joint_path)
        steps = np.abs(np.diff(result.joint_path, axis=0)).max(axis=1)
        spacing = np.linalg.norm(np.diff(rec.positions, axis=0), axis=1)
        assert np.all(steps <= [joint_step_bound(IKOptions(), d) for d in spacing])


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
    assert info.value.kind == "unreachable"


def test_branch_flip_between_close_nodes_is_refused(model) -> None:
    # Joint 2 sits at its lower limit; 5 mm further this branch ends (the limit blocks it after
    # about 1 mm) and the nearest solution is on another branch, 2.9 rad away.
    q = np.array([1.912, 0.8253, -1.9541, 2.6977, 3.1543, 4.6844, 6.2793])
    pose = model.fk(q)
    path = np.array([pose.translation, pose.translation + np.array([-0.00251, 0.00061, -0.00428])])
    rotations = np.array([pose.rotation, pose.rotation])
    with pytest.raises(IKError) as info:
        solve_path(model, path, q, rotations, TIGHT)
    assert info.value.index == 1 and info.value.reason.startswith("joint jump")
    assert info.value.kind == "joint-jump"


def test_a_plan_through_a_branch_flip_is_refused_as_a_joint_jump(model) -> None:
    """The planner's refusal keeps the IK's kind (it once named every IK failure unreachable)."""
    from springline.bridge.planner import PLANNING_TITLES, PlanningError, plan_execution
    from springline.schemas.robot import ExecuteRequest

    q = np.array([1.912, 0.8253, -1.9541, 2.6977, 3.1543, 4.6844, 6.2793])
    p = model.fk_position(q)
    points = np.array([p, p + np.array([-0.00251, 0.00061, -0.00428])])
    request = ExecuteRequest(reproduction=points.tolist(), orientation="hold")
    with pytest.raises(PlanningError) as info:
        plan_execution(model, request, points, q, "test")
    assert info.value.kind == "joint-jump" and info.value.node == 1
    assert "joint jump" in str(info.value) and "joint-jump" in PLANNING_TITLES


def test_jump_bound_grows_with_node_spacing(model) -> None:
    # The paper-like case: held orientation, nodes 71 mm apart, a 0.48 rad step (the former
    # fixed bound of 0.35 rad refused it).
    q = np.array([3.78, 2.72, 3.58, 5.07, 3.89, 3.3, 2.67])
    pose = model.fk(q)
    path = np.array([pose.translation, pose.translation + np.array([0.065, -0.0216, -0.0188])])
    rotations = np.array([pose.rotation, pose.rotation])
    result = solve_path(model, path, q, rotations, TIGHT)
    step = np.abs(np.diff(result.joint_path, axis=0)).max()
    assert 0.45 < step <= joint_step_bound(TIGHT, 0.071)
    assert_solved(result, TIGHT)
    opts = IKOptions()
    assert joint_step_bound(opts, 0.001) < 0.3 < 0.48 < joint_step_bound(opts, 0.071)
    assert joint_step_bound(opts, 0.0, 0.2) > joint_step_bound(opts, 0.0)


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
