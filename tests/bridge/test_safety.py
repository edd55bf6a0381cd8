"""Command clamping (bridge side) and command checks (robot side)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from springline.bridge.model import RobotModel
from springline.bridge.safety import UnsafeCommand, check_command, clamp_velocity

MODEL = RobotModel("jaco2")
LIM = MODEL.limits
vectors = st.lists(st.floats(-5, 5), min_size=7, max_size=7).map(np.array)


@settings(max_examples=200, deadline=None)
@given(vectors, vectors, st.floats(0.0, 1.0))
def test_clamped_commands_pass_the_robot_check(v, v_prev, where) -> None:
    v_prev = np.clip(v_prev, -LIM.velocity, LIM.velocity)
    q = LIM.lower + where * (LIM.upper - LIM.lower)
    out = clamp_velocity(v, v_prev, q, LIM, 0.01).velocity
    assert np.all(np.abs(out) <= LIM.velocity)
    # per joint: within the acceleration bound, or stopped at a position limit
    assert np.all((np.abs(out - v_prev) <= LIM.acceleration * 0.01 + 1e-12) | (out == 0))
    assert check_command(q, out, LIM, 0.01) is None


def test_non_finite_commands_are_refused() -> None:
    v = np.zeros(7)
    v[2] = np.nan
    with pytest.raises(UnsafeCommand):
        clamp_velocity(v, np.zeros(7), MODEL.rest, LIM, 0.01)
    assert check_command(MODEL.rest, v, LIM, 0.01) == "non-finite velocity"


def test_robot_check_names_the_joint() -> None:
    v = np.zeros(7)
    v[4] = 1.0
    assert "joint 5 velocity" in check_command(MODEL.rest, v, LIM, 0.01)
    q = MODEL.rest.copy()
    q[1] = LIM.lower[1] + 1e-4
    v = np.zeros(7)
    v[1] = -0.5
    assert "joint 2 would leave" in check_command(q, v, LIM, 0.01)
    assert "expected 7" in check_command(q, np.zeros(6), LIM, 0.01)
