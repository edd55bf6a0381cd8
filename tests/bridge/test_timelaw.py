"""Motion along the certified path: limits at every 1 kHz sample, the tool within tolerance
of the polyline (checked here independently, with Pinocchio and a brute-force distance),
rest at both ends, duration independent of the sampling density, clear refusals."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from springline.bridge.kinematics import BatchFK, rotation_angles
from springline.bridge.model import RobotModel, quaternion_xyzw
from springline.bridge.path import PathOptions
from springline.bridge.planner import PlanningError, plan_execution
from springline.bridge.timelaw import (
    TimeLawError,
    _reach,
    plan_motion,
    ramp_distance,
    spline_extrema,
)
from springline.schemas.robot import ExecuteRequest

MODEL = RobotModel("jaco2")
DT = 1e-3
REL = 1e-9


def joint_walk(seed: int, n: int, span: float) -> np.ndarray:
    """A smooth random joint path of n samples around the rest posture (reachable by
    construction: its forward kinematics is the tool path)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)[:, None]
    k = np.arange(1, 3)[None, :]
    amp = rng.uniform(-span, span, (2, 7)) / k.T
    phase = rng.uniform(0, 2 * np.pi, (2, 7))
    q = MODEL.rest + sum(
        amp[i] * (np.sin(np.pi * k[0, i] * s + phase[i]) - np.sin(phase[i])) for i in range(2)
    )
    return np.clip(q, MODEL.limits.lower + 0.05, MODEL.limits.upper - 0.05)


def distance_to_polyline(x: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Brute force: the distance of every point of x to every segment of pts, smallest kept."""
    a, b = pts[:-1], pts[1:]
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    rel = x[:, None, :] - a[None]
    f = np.clip(np.einsum("mij,ij->mi", rel, d) / dd, 0.0, 1.0)
    return np.linalg.norm(rel - f[..., None] * d[None], axis=2).min(axis=1)


def check_plan(planned, request: ExecuteRequest, points: np.ndarray) -> None:
    """Every limit at every millisecond, rest at both ends, the tool on the path."""
    traj = planned.trajectory
    limits = MODEL.limits.scaled(request.speed_scale)
    t = np.append(np.arange(0.0, traj.duration, DT), traj.duration)
    q, v, a, jerk = traj.evaluate(t)
    assert np.all(np.abs(v) <= limits.velocity * (1 + REL)), "velocity limit"
    assert np.all(np.abs(a) <= limits.acceleration * (1 + REL)), "acceleration limit"
    assert np.all(np.abs(jerk) <= limits.jerk * (1 + REL)), "jerk limit"
    fd_jerk = np.diff(a, axis=0) / np.diff(t)[:, None]  # also between the samples
    assert np.all(np.abs(fd_jerk) <= limits.jerk * (1 + 1e-6) + 1e-9), "jerk between samples"
    assert np.all(q >= MODEL.limits.lower) and np.all(q <= MODEL.limits.upper), "positions"
    lo, hi = traj.extrema()
    assert np.all(lo >= MODEL.limits.lower) and np.all(hi <= MODEL.limits.upper)
    for end in (0, -1):
        np.testing.assert_allclose(v[end], 0.0, atol=1e-9)
        np.testing.assert_allclose(a[end], 0.0, atol=1e-9)
    np.testing.assert_allclose(q[0], planned.plan.start_position, atol=1e-12)
    # the tool, by Pinocchio (not the planner's batched FK), every 7th sample and the ends
    pick = np.unique(np.r_[np.arange(0, len(t), 7), len(t) - 1])
    tool = MODEL.fk_path(q[pick])
    start_tool = MODEL.fk_position(np.array(planned.plan.start_position))
    path = points if planned.plan.approach is None else np.vstack([start_tool, points])
    dist = distance_to_polyline(tool, path)
    assert dist.max() <= request.path_tolerance, f"{dist.max() * 1e3:.3f} mm off the path"
    assert planned.plan.max_path_deviation <= request.path_tolerance
    np.testing.assert_allclose(tool[-1], points[-1], atol=request.path_tolerance)
    assert len(planned.plan.times) == len(points) and np.all(np.diff(planned.plan.times) >= 0)


@st.composite
def pose_paths(draw) -> tuple[np.ndarray, np.ndarray, float, int]:
    """FK of a smooth random joint path: positions, quaternions, speed scale, node count."""
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(10, 300))
    span = draw(st.floats(0.05, 0.5))
    q = joint_walk(seed, n, span)
    poses = [MODEL.fk(qi) for qi in q]
    pts = np.array([p.translation for p in poses])
    quats = np.array([quaternion_xyzw(p.rotation) for p in poses])
    return q, np.hstack([pts, quats]), draw(st.floats(0.05, 1.0)), n


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pose_paths(), st.sampled_from(["free", "pose"]))
def test_random_paths_hold_every_limit_and_the_path(case, mode) -> None:
    q, poses, scale, _ = case
    points = poses[:, :3]
    orientation = "free" if mode == "free" else {"quaternions": poses[:, 3:].tolist()}
    request = ExecuteRequest(
        reproduction=points.tolist(), orientation=orientation, speed_scale=scale
    )
    planned = plan_execution(MODEL, request, points, q[0], "test")
    check_plan(planned, request, points)
    if mode == "pose":
        traj = planned.trajectory
        t = np.arange(0.0, traj.duration, 5 * DT)
        rot = np.array([MODEL.fk(qi).rotation for qi in traj.evaluate(t)[0]])
        assert planned.plan.max_orientation_deviation <= request.orientation_tolerance
        assert rot.shape[0] == len(t)


def arc(n: int, radius: float = 0.1) -> np.ndarray:
    """The bench's arc: a smooth tool path of n nodes from the rest posture."""
    p = MODEL.fk_position(MODEL.rest)
    a = np.linspace(0, 1.5 * np.pi, n)
    return p + radius * np.stack([np.zeros(n), np.sin(a), 1 - np.cos(a)], axis=1)


def test_hold_keeps_the_orientation_and_the_duration_does_not_grow_with_density() -> None:
    durations = {}
    for n in (10, 50, 150, 300):
        points = arc(n)
        request = ExecuteRequest(reproduction=points.tolist(), orientation="hold")
        planned = plan_execution(MODEL, request, points, MODEL.rest, "test")
        check_plan(planned, request, points)
        traj = planned.trajectory
        q = traj.evaluate(np.arange(0.0, traj.duration, 10 * DT))[0]
        fk = BatchFK(MODEL.model, MODEL.tool_id)
        angle = rotation_angles(fk(q)[1], MODEL.fk(MODEL.rest).rotation)
        assert angle.max() <= request.orientation_tolerance
        durations[n] = traj.duration
    # dense samplings of one curve agree; the 10-node polyline has real corners to round
    assert durations[300] <= 1.1 * durations[10], durations
    assert abs(durations[300] / durations[150] - 1) < 0.1, durations
    assert abs(durations[150] / durations[50] - 1) < 0.1, durations


def test_speed_scale_slows_the_motion() -> None:
    points = arc(50)
    fast = plan_execution(
        MODEL,
        ExecuteRequest(reproduction=points.tolist(), speed_scale=1.0),
        points,
        MODEL.rest,
        "a",
    ).plan.duration
    slow = plan_execution(
        MODEL,
        ExecuteRequest(reproduction=points.tolist(), speed_scale=0.25),
        points,
        MODEL.rest,
        "b",
    ).plan.duration
    assert slow > 2.0 * fast


def test_the_approach_is_a_straight_line_held_to_the_tolerance() -> None:
    points = arc(40)
    q0 = MODEL.rest + np.array([0.05, -0.05, 0.05, 0.05, 0.0, 0.05, 0.0])
    request = ExecuteRequest(reproduction=points.tolist(), orientation="free", sample_hz=200)
    planned = plan_execution(MODEL, request, points, q0, "test")
    plan = planned.plan
    assert plan.approach is not None
    start = MODEL.fk_position(q0)
    assert plan.approach.distance == pytest.approx(np.linalg.norm(start - points[0]))
    check_plan(planned, request, points)
    # the approach part itself lies on the segment from the start to node 0
    samples = plan.samples
    assert samples is not None and samples.rate_hz == 200
    t = np.array(samples.t)
    tool = np.array(samples.tool_positions)[t <= plan.approach.duration]
    line = distance_to_polyline(tool, np.vstack([start, points[0]]))
    assert line.max() <= request.path_tolerance
    np.testing.assert_allclose(
        MODEL.fk_path(np.array(samples.positions[-1:]))[0], points[-1], atol=request.path_tolerance
    )


def test_a_start_too_far_is_refused_with_the_distance() -> None:
    points = arc(20) + np.array([0.0, 0.0, -0.3])
    request = ExecuteRequest(reproduction=points.tolist(), max_approach=0.1)
    with pytest.raises(PlanningError) as err:
        plan_execution(MODEL, request, points, MODEL.rest, "test")
    assert err.value.kind == "not-at-start" and err.value.node == 0
    assert "mm from node 0" in err.value.detail


def test_a_tolerance_that_cannot_be_met_is_refused_naming_a_node() -> None:
    points = arc(10)
    request = ExecuteRequest(reproduction=points.tolist(), path_tolerance=1e-5)
    with pytest.raises(PlanningError) as err:
        plan_execution(
            MODEL, request, points, MODEL.rest, "test", path_options=PathOptions(max_rounds=1)
        )
    assert err.value.kind == "path-tolerance" and 0 <= err.value.node < len(points)


def test_batch_fk_matches_pinocchio() -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(np.maximum(MODEL.limits.lower, -7), np.minimum(MODEL.limits.upper, 7), (300, 7))
    pos, rot = BatchFK(MODEL.model, MODEL.tool_id)(q)
    for i in range(0, 300, 7):
        pose = MODEL.fk(q[i])
        np.testing.assert_allclose(pos[i], pose.translation, atol=1e-12)
        np.testing.assert_allclose(rot[i], pose.rotation, atol=1e-12)


def test_spline_extrema_are_exact_and_limits_refuse() -> None:
    rng = np.random.default_rng(5)
    control = MODEL.rest + rng.uniform(-0.3, 0.3, (12, 7))
    knots = np.concatenate([[0.0] * 4, np.linspace(0, 1, 10)[1:-1], [1.0] * 4])
    spline = BSpline(knots, control, 3)
    lo, hi = spline_extrema(spline)
    dense = spline(np.linspace(0, 1, 200001))
    np.testing.assert_allclose(lo, dense.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(hi, dense.max(axis=0), atol=1e-9)
    # a joint path that dips below joint 2's lower limit is refused, naming the joint
    bad = control.copy()
    bad[4:8, 1] = MODEL.limits.lower[1] - 0.05  # four in a row: the spline follows them
    with pytest.raises(TimeLawError, match="joint 2"):
        plan_motion(BSpline(knots, bad, 3), MODEL.limits)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(0.0, 0.3),
    st.floats(1e-6, 0.2),
    st.floats(1e-3, 0.5),
    st.floats(1e-2, 2.0),
    st.floats(5e-2, 10.0),
)
def test_the_reachable_speed_is_the_largest_whose_ramp_fits(v0, length, vmax, amax, jmax) -> None:
    # the closed form inverts `ramp_distance`: its ramp fits the section, a faster one does not
    v = _reach(v0, length, vmax, amax, jmax)
    assert v <= vmax
    if v0 >= vmax:
        assert v == vmax
        return
    assert v >= v0
    assert ramp_distance(v0, v, amax, jmax) <= length
    if v < vmax:
        assert ramp_distance(v0, v + 1e-6 * max(v, 1e-3), amax, jmax) > length
