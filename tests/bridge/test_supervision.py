"""Supervision of the command stream against a mock robot process that injects faults.

A frozen arm passes the following-error bound and the execution stops and faults at once; a
stall never makes the bridge command a catch-up beyond the plan's scaled limits; `done` only
when the tool is at the last node; a lagging or command-dropping arm still completes.
"""

from __future__ import annotations

import re
import subprocess

import numpy as np
import pytest
from bridge_support import springline
from supervision_support import (
    MODEL,
    command_excess,
    following_error,
    scaled_limits,
    start_fault_stack,
    sweep,
    trace,
)

from springline.bridge.stream import DEFAULT_FOLLOWING_ERROR

SCALE = 0.3
FREEZE_AFTER = 1.0
BOUND = 0.05
LONG = (0.0, 0.3, -0.2)  # 10 nodes: about 6 s at speed 0.3, joints 1 and 3 at their cap
SHORT = (0.0, -0.02, 0.0)  # 3 nodes: 1.4 s at speed 0.3, 16 mrad left to go after 1 s


@pytest.fixture(scope="module")
def frozen(module_stacks):
    """Bridge bound 0.05 rad; the arm freezes 1 s into every execution, for good."""
    return start_fault_stack(
        module_stacks,
        ("--freeze-after", str(FREEZE_AFTER)),
        ("--following-error", str(BOUND)),
    )


def execute(stack, offset, n, scale=SCALE):
    """Execute a sweep from where the arm is; (plan, final status, trace)."""
    body = {"reproduction": sweep(stack, offset, n), "orientation": "hold", "speed_scale": scale}
    plan, err = stack.query("execute", body)
    assert err is None, err
    final = stack.wait_done(plan["execution"], timeout=plan["duration"] + 60)
    return plan, final, trace(stack, plan["execution"])


def test_a_frozen_arm_faults_within_0_3_s_of_passing_the_bound(frozen) -> None:
    plan, final, tr = execute(frozen, LONG, 10)
    assert plan["following_error"] == [BOUND] * MODEL.nq
    assert final["state"] == "fault", final
    match = re.fullmatch(
        r"following error: joint (\d) at (\d\.\d{4}) rad \(bound 0\.05 rad\)", final["message"]
    )
    assert match, final["message"]
    assert float(match[2]) >= BOUND
    ts, err = following_error(tr, tr.final_t)
    # The bridge judges each state against its reference at the state's arrival on its own
    # clock; this recorder's arrivals differ by the transport's latency (a loaded machine: up
    # to a few ms, ~1 mrad here). Passing 95 % of the bound is taken as passing it: an earlier
    # crossing only makes the 0.3 s bound below stricter.
    over = np.flatnonzero((err > 0.95 * BOUND).any(axis=1))
    assert over.size, f"the recorded following error never neared the bound: {err.max():.4f}"
    t_pass = ts[over[0]]
    assert t_pass - tr.command_t[0] >= FREEZE_AFTER  # it followed until it froze
    assert tr.final_t - t_pass <= 0.3, f"fault {tr.final_t - t_pass:.3f} s after the bound"
    # every command within the scaled limits; the stop starts from the arm's own velocity
    # (zero: it is frozen), so the last command is zero and the only step exempt is into it
    v_ratio, a_ratio = command_excess(tr, SCALE, skip={len(tr.velocity) - 1})
    assert v_ratio <= 1 + 1e-9 and a_ratio <= 1 + 1e-6, (v_ratio, a_ratio)
    assert not np.any(tr.velocity[-1])
    assert not frozen.recorder.get("refusals")


def test_done_is_never_reported_short_of_the_last_node(frozen) -> None:
    # frozen 1 s into a 1.4 s move: the remaining error stays under the bound, so the
    # settle phase is what must refuse to call it done
    plan, final, tr = execute(frozen, SHORT, 3)
    assert plan["duration"] > FREEZE_AFTER + 0.2
    assert final["state"] == "fault", final
    match = re.fullmatch(
        r"settle timeout: tool (\d+\.\d) mm from the last node after 2 s "
        r"\(tolerance 0\.1 mm\)",
        final["message"],
    )
    assert match, final["message"]
    tool = MODEL.fk_position(tr.state_q[-1])
    last = MODEL.fk_position(np.array(plan["joint_path"][-1]))
    assert float(match[1]) == pytest.approx(np.linalg.norm(tool - last) * 1e3, abs=0.2)
    assert float(match[1]) > 1.0
    v_ratio, a_ratio = command_excess(tr, SCALE, skip={len(tr.velocity) - 1})
    assert v_ratio <= 1 + 1e-9 and a_ratio <= 1 + 1e-6, (v_ratio, a_ratio)


def test_a_stall_never_makes_a_catch_up_beyond_the_scaled_limits(start_stack) -> None:
    # the reviewer's case: blocked 3 s at speed 0.3, then released; with a bound too large
    # to fault, the bridge still never asks (nor the arm does) more than the scaled limits
    stack = start_fault_stack(
        start_stack,
        ("--freeze-after", str(FREEZE_AFTER), "--freeze-for", "3"),
        ("--following-error", "10"),
    )
    plan, final, tr = execute(stack, LONG, 10)
    assert plan["duration"] > FREEZE_AFTER + 3.5  # released well before the end
    # 3 s behind and never faster than the plan's cap, it may not make the last node within
    # the settle timeout: then a fault says how far it was, never a premature done
    assert final["state"] == "done" or final["message"].startswith("settle timeout"), final
    lim = scaled_limits(SCALE)
    v_ratio, a_ratio = command_excess(tr, SCALE)
    assert v_ratio <= 1 + 1e-9 and a_ratio <= 1 + 1e-6, (v_ratio, a_ratio)
    assert np.all(np.abs(tr.state_v) <= lim.velocity * (1 + 1e-9)), "the arm went faster"
    released = tr.state_t > tr.command_t[0] + FREEZE_AFTER + 3.0
    assert np.any(np.abs(tr.state_v[released]) > 0.5 * lim.velocity), "no motion after release"


@pytest.mark.parametrize(
    "fault", [("--lag", "0.05"), ("--drop-rate", "0.2", "--seed", "7")], ids=["lag", "drop"]
)
def test_a_lagging_or_dropping_arm_still_completes(start_stack, fault) -> None:
    stack = start_fault_stack(start_stack, fault)
    plan, final, tr = execute(stack, LONG, 10, scale=1.0)
    assert plan["following_error"] == [DEFAULT_FOLLOWING_ERROR] * MODEL.nq
    assert final["state"] == "done" and final["message"] == "", final
    tool = MODEL.fk_position(tr.state_q[-1])
    assert np.linalg.norm(tool - MODEL.fk_position(np.array(plan["joint_path"][-1]))) < 1e-3
    _, err = following_error(tr, tr.final_t)
    assert err.max() < DEFAULT_FOLLOWING_ERROR / 2, err.max()
    v_ratio, a_ratio = command_excess(tr, 1.0)
    assert v_ratio <= 1 + 1e-9 and a_ratio <= 1 + 1e-6, (v_ratio, a_ratio)
    assert not stack.recorder.get("refusals")


@pytest.mark.parametrize(
    ("command", "args", "says"),
    [
        ("bridge", ("--following-error", "0.1,0.2"), "1 or 7 values"),
        ("bridge", ("--following-error", "-1"), "positive"),
        ("mock-robot", ("--drop-rate", "1.5"), "drop_rate"),
        ("mock-robot", ("--lag", "-0.1"), "lag"),
    ],
)
def test_fault_options_are_checked(command, args, says) -> None:
    run = subprocess.run(
        springline(command, *args), capture_output=True, text=True, timeout=120, check=False
    )
    assert run.returncode == 2 and says in run.stderr, run.stderr


def test_following_violation_names_the_worst_joint_against_its_own_bound() -> None:
    from springline.bridge.safety import following_violation
    from springline.bridge.stream import following_bounds, parse_following_error

    bound = following_bounds(parse_following_error("0.05,0.05,0.05,0.05,0.1,0.1,0.1", 7), 7)
    ref = np.zeros(7)
    assert following_violation(ref, ref + 0.049, following_bounds((0.05,), 7)) is None
    measured = np.array([0.0, 0.081, 0.0, 0.0, 0.09, 0.0, 0.0])
    assert following_violation(ref, measured, bound) == (
        "following error: joint 2 at 0.0810 rad (bound 0.05 rad)"
    )
    assert following_violation(ref, -measured, bound).startswith("following error: joint 2")
    with pytest.raises(ValueError, match="1 or 7 values"):
        parse_following_error("0.1,0.1", 7)
    with pytest.raises(ValueError, match="numbers"):
        parse_following_error("fast", 7)
