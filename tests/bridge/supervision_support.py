"""Helpers of the supervision tests: a stack whose mock robot injects faults, and what the
recorded joint_command / joint_state say about following error and command limits."""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from bridge_support import (
    STARTUP_TIMEOUT,
    TEST_COMMAND_TIMEOUT,
    Stack,
    endpoint,
    free_port,
    springline,
    wait_for,
)

from springline.bridge.model import RobotModel

MODEL = RobotModel("jaco2")
PERIOD = 0.01


def start_fault_stack(
    start_stack: Callable[..., Stack],
    mock_args: tuple[str, ...] = (),
    bridge_args: tuple[str, ...] = (),
) -> Stack:
    """A bridge from `start_stack` plus a mock robot started with `mock_args` (fault options).

    The mock robot joins the stack's processes, so the fixture's cleanup stops it.
    """
    stack = start_stack(mock=False, bridge_args=bridge_args)
    log = next(iter(stack.logs.values())).with_name(f"mock-faults-{free_port()}.log")
    args = ["mock-robot", "--robot", stack.robot, "--listen", endpoint(free_port())]
    args += ["--command-timeout", str(TEST_COMMAND_TIMEOUT), "--connect"]
    args += [endpoint(stack.bridge_port), *mock_args]
    stack.logs["mock"] = log
    with log.open("w") as fh:
        stack.processes["mock"] = subprocess.Popen(
            springline(*args), stdout=fh, stderr=subprocess.STDOUT
        )

    def up() -> bool:
        proc = stack.processes["mock"]
        if proc.returncode is not None or proc.poll() is not None:
            raise AssertionError(f"mock robot exited:\n{stack.log('mock')}")
        alive = f"springline/v1/alive/robot/{stack.robot}" in stack.alive()
        return alive and bool(stack.recorder.get("joint_state"))

    wait_for(up, STARTUP_TIMEOUT, "the mock robot to come up", poll=0.2)
    return stack


def sweep(stack: Stack, offset: tuple[float, float, float] = (0.0, 0.15, -0.1), n: int = 30):
    """A straight tool sweep from where the arm is (n nodes)."""
    q = np.array(stack.recorder.get("joint_state")[-1]["position"])
    p = MODEL.fk_position(q)
    return (p + np.outer(np.linspace(0, 1, n), offset)).tolist()


@dataclass(frozen=True)
class Trace:
    """One execution as recorded: times are the publishers' stamps (wall clock, one machine).

    Stamps, not the test's arrival times: a stall of the test process bunches arrivals.
    """

    command_t: np.ndarray
    command_seq: np.ndarray
    reference: np.ndarray  # commanded position (the reference at the bridge's tick)
    velocity: np.ndarray  # commanded velocity
    state_t: np.ndarray
    state_q: np.ndarray
    state_v: np.ndarray
    final_t: float | None
    final: dict | None


def trace(stack: Stack, execution: str) -> Trace:
    """Commands of `execution`, the states received while they flowed, and its final status."""
    with stack.recorder.lock:
        cmds = [(t, m) for t, m in stack.recorder.messages["joint_command"]]
        states = list(stack.recorder.messages["joint_state"])
        statuses = list(stack.recorder.messages["status"])
    cmds = [(m["stamp"], m) for _, m in cmds if m["execution"] == execution]
    assert cmds, f"no command of {execution}"
    t_first, t_last = cmds[0][0], cmds[-1][0]
    states = [(m["stamp"], m) for _, m in states if t_first <= m["stamp"] <= t_last]
    final = [
        (m["stamp"], m)
        for _, m in statuses
        if m.get("execution") == execution and m["state"] in ("done", "stopped", "fault")
    ]
    return Trace(
        np.array([t for t, _ in cmds]),
        np.array([m["seq"] for _, m in cmds]),
        np.array([m["position"] for _, m in cmds]),
        np.array([m["velocity"] for _, m in cmds]),
        np.array([t for t, _ in states]),
        np.array([m["position"] for _, m in states]).reshape(-1, MODEL.nq),
        np.array([m["velocity"] for _, m in states]).reshape(-1, MODEL.nq),
        final[0][0] if final else None,
        final[0][1] if final else None,
    )


def following_error(tr: Trace, until: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(state stamps, |reference - measured| per joint) for the states up to `until`.

    The reference at a state's stamp is the commanded position interpolated there (what the
    bridge compares: its reference when the state arrived), linearly extrapolated past the
    last tracking command. The last command, the stop's zero, carries the measured position
    and is left out.
    """
    keep = tr.state_t <= (until if until is not None else np.inf)
    ts, q = tr.state_t[keep], tr.state_q[keep]
    ct, ref = tr.command_t[:-1], tr.reference[:-1]
    slope = (ref[-1] - ref[-2]) / (ct[-1] - ct[-2]) if len(ct) > 1 else np.zeros(MODEL.nq)
    at = np.column_stack([np.interp(ts, ct, ref[:, j]) for j in range(MODEL.nq)])
    past = ts > ct[-1]
    at[past] = ref[-1] + np.outer(ts[past] - ct[-1], slope)
    return ts, np.abs(at - q)


def scaled_limits(speed_scale: float):
    """The robot's limits times `speed_scale` (what every command must respect)."""
    return MODEL.limits.scaled(speed_scale)


def command_excess(
    tr: Trace, speed_scale: float, skip: set[int] = frozenset()
) -> tuple[float, float]:
    """Largest |v| / scaled vmax and |dv| / (scaled amax * period) over consecutive commands.

    Steps into a command index in `skip` are left out of the acceleration figure (the step
    to the arm's own velocity when a fault stop starts, see docs/bridge.md).
    """
    lim = scaled_limits(speed_scale)
    v_ratio = float(np.max(np.abs(tr.velocity) / lim.velocity))
    consecutive = np.flatnonzero(np.diff(tr.command_seq) == 1)
    consecutive = np.array([i for i in consecutive if i + 1 not in skip], dtype=int)
    if consecutive.size == 0:
        return v_ratio, 0.0
    dv = np.abs(tr.velocity[consecutive + 1] - tr.velocity[consecutive])
    return v_ratio, float(np.max(dv / (lim.acceleration * PERIOD)))
