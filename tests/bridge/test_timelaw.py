"""Time law: every limit holds at every 1 kHz sample, through every waypoint, rest at both ends."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from springline.bridge.model import Limits, RobotModel
from springline.bridge.timelaw import TimeLawError, _check_positions, plan_trajectory

MODEL = RobotModel("jaco2")
DT = 1e-3
REL = 1e-9


@st.composite
def joint_paths(draw) -> tuple[np.ndarray, float]:
    """Random walks of 2..12 waypoints inside the limits (0.3 rad clear), and a speed scale."""
    lim = MODEL.limits
    lo, hi = np.maximum(lim.lower, -4.0) + 0.3, np.minimum(lim.upper, 4.0) - 0.3
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(2, 12))
    step = draw(st.floats(0.001, 0.4))
    rng = np.random.default_rng(seed)
    q = [lo + rng.random(7) * (hi - lo)]
    for _ in range(n - 1):
        q.append(np.clip(q[-1] + rng.uniform(-step, step, 7), lo, hi))
    if draw(st.booleans()):  # sometimes a repeated waypoint
        q.insert(draw(st.integers(0, len(q) - 1)), q[draw(st.integers(0, len(q) - 1))].copy())
    return np.array(q), draw(st.floats(0.05, 1.0))


def check_limits_at_every_sample(traj, waypoints: np.ndarray, limits: Limits) -> None:
    t, q, v, a = traj.sample(DT)
    jerk = np.diff(a, axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(v) <= limits.velocity * (1 + REL) + 1e-12), "velocity limit"
    assert np.all(np.abs(a) <= limits.acceleration * (1 + REL) + 1e-12), "acceleration limit"
    assert np.all(np.abs(jerk) <= limits.jerk * (1 + 1e-6) + 1e-6), "jerk limit"
    assert np.all(q >= limits.lower) and np.all(q <= limits.upper), "position limit"
    lo, hi = traj.extrema()
    assert np.all(lo >= limits.lower) and np.all(hi <= limits.upper)
    # at rest at both ends, through every waypoint (exactly, at its time)
    np.testing.assert_allclose(v[0], 0, atol=1e-8)
    np.testing.assert_allclose(v[-1], 0, atol=1e-8)
    np.testing.assert_allclose(q[0], waypoints[0], atol=1e-12)
    np.testing.assert_allclose(q[-1], waypoints[-1], atol=1e-9)
    for ti, wi in zip(traj.node_times, waypoints, strict=True):
        np.testing.assert_allclose(traj.at(float(ti))[0], wi, atol=1e-8)
    assert np.all(np.diff(traj.node_times) >= 0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(joint_paths())
def test_every_limit_holds_at_every_millisecond(case) -> None:
    waypoints, scale = case
    limits = MODEL.limits.scaled(scale)
    traj = plan_trajectory(waypoints, limits)
    check_limits_at_every_sample(traj, waypoints, limits)


def test_recorded_dense_path_holds_every_limit(recordings) -> None:
    waypoints = recordings[1].joints[::3]
    traj = plan_trajectory(waypoints, MODEL.limits)
    check_limits_at_every_sample(traj, waypoints, MODEL.limits)
    assert traj.path_deviation() < 0.1


def test_slower_scale_takes_longer() -> None:
    w = np.array([MODEL.rest, MODEL.rest + 0.5, MODEL.rest + np.array([0.5, 0, 0.5, 0, 0.5, 0, 0])])
    fast = plan_trajectory(w, MODEL.limits.scaled(1.0)).duration
    slow = plan_trajectory(w, MODEL.limits.scaled(0.25)).duration
    assert slow > 2 * fast > 0


def test_single_waypoint_is_an_empty_trajectory() -> None:
    traj = plan_trajectory(MODEL.rest[None], MODEL.limits)
    assert traj.duration == 0.0
    q, v, _ = traj.at(1.0)
    np.testing.assert_allclose(q, MODEL.rest)
    np.testing.assert_allclose(v, 0)


def test_waypoint_outside_the_limits_is_refused() -> None:
    bad = MODEL.rest.copy()
    bad[1] = 0.1  # joint 2 below 47 degrees
    with pytest.raises(TimeLawError) as info:
        plan_trajectory(np.array([MODEL.rest, bad]), MODEL.limits)
    assert info.value.index == 1 and "joint 2" in info.value.reason


def test_position_extrema_beyond_the_limits_are_refused() -> None:
    w = np.array([MODEL.rest, MODEL.rest + 0.4, MODEL.rest])
    traj = plan_trajectory(w, MODEL.limits)
    lim = MODEL.limits
    narrow = Limits(lim.lower, MODEL.rest + 0.3, lim.velocity, lim.acceleration, lim.jerk)
    with pytest.raises(TimeLawError) as info:
        _check_positions(traj, narrow)
    assert "outside its limits" in info.value.reason


def test_non_finite_path_is_refused() -> None:
    w = np.array([MODEL.rest, MODEL.rest * np.nan])
    with pytest.raises(TimeLawError):
        plan_trajectory(w, MODEL.limits)
