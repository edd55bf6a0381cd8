"""Control never waits behind work: cancel under maximum-size planning load, planning limits
(queue full, too many nodes, time limit), refusals as application/problem+json."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
from bridge_support import wait_moving
from reliability_support import MODEL, arm_q, line, rest_stamp

MAX_NODES = 20_000
SPEED = 0.6


def heavy_path(q: np.ndarray, nodes: int = MAX_NODES) -> list[list[float]]:
    """`nodes` nodes on a wiggly 15 cm line from the tool of `q`: seconds of planning."""
    s = np.linspace(0.0, 1.0, nodes)
    pts = MODEL.fk_position(q) + np.outer(s, [0.0, -0.075, -0.15])
    pts[:, 0] += 0.01 * np.sin(40.0 * s)
    return pts.tolist()


@pytest.fixture(scope="module")
def stack(module_stacks):
    return module_stacks()


def raw_query(stack, name: str, body, timeout: float = 60.0):
    """(ok payload, err payload, err encoding) of one query."""
    key = f"springline/v1/robots/{stack.robot}/{name}"
    payload = body if isinstance(body, str) else json.dumps(body)
    for reply in stack.session.get(key, payload=payload, timeout=timeout):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes()), None, None
        return None, json.loads(reply.err.payload.to_bytes()), str(reply.err.encoding)
    pytest.fail(f"no reply to {key}")


def cancel_and_stop(stack, load: bool) -> tuple[float, float]:
    """Run a motion, cancel it (under `load`: ten maximum-size plan queries, as in the issue:
    one planned, two queued, the rest refused as busy); (cancel latency, time to rest beyond the
    stopping time from the velocity the arm had)."""
    q = arm_q(stack)
    since = time.monotonic()
    plan, err = stack.query("execute", {"reproduction": line(q, 0.12, 30), "speed_scale": SPEED})
    assert err is None, err
    wait_moving(stack, since)
    workers = []
    if load:
        body = json.dumps({"reproduction": heavy_path(q)})  # serialised once, here
        for _ in range(10):
            t = threading.Thread(target=raw_query, args=(stack, "plan", body))
            t.start()
            workers.append(t)
    time.sleep(0.5)  # the same point of the motion either way (the plans are being planned)
    t0, wall0 = time.monotonic(), time.time()
    reply, err = stack.query("cancel", {"execution": plan["execution"]})
    latency = time.monotonic() - t0
    assert err is None and reply["cancelled"], (reply, err)
    final = stack.wait_done(plan["execution"], timeout=30)
    assert final["state"] == "stopped" and final["message"] == "cancelled", final
    stop = rest_stamp(stack, t0) - wall0
    for t in workers:
        t.join(timeout=120)
    return latency, stop - stopping_time(stack, t0, wall0, SPEED)


def stopping_time(stack, since: float, wall: float, speed_scale: float) -> float:
    """How long the bridge's stop takes from the arm's velocity at wall time `wall`: Ruckig's
    velocity interface down to zero under the scaled limits (plus one period to act on it)."""
    import ruckig

    states = stack.recorder.get("joint_state", since - 1.0)
    v = np.array(min(states, key=lambda m: abs(m["stamp"] - wall))["velocity"])
    lim = MODEL.limits.scaled(speed_scale)
    otg, inp, out = ruckig.Ruckig(7), ruckig.InputParameter(7), ruckig.Trajectory(7)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.current_position, inp.current_velocity = [0.0] * 7, v.tolist()
    inp.current_acceleration = [0.0] * 7
    inp.target_velocity, inp.target_acceleration = [0.0] * 7, [0.0] * 7
    inp.max_velocity, inp.max_acceleration = lim.velocity.tolist(), lim.acceleration.tolist()
    inp.max_jerk = lim.jerk.tolist()
    otg.calculate(inp, out)
    return out.duration + 0.01


def test_cancel_answered_within_100_ms_and_the_arm_stops_in_time_under_planning_load(
    stack,
) -> None:
    _, late_idle = cancel_and_stop(stack, load=False)
    latency, late_loaded = cancel_and_stop(stack, load=True)
    print(
        f"cancel latency {latency * 1e3:.1f} ms; at rest {late_idle * 1e3:+.0f} ms (idle), "
        f"{late_loaded * 1e3:+.0f} ms (loaded) after the stopping time"
    )
    assert latency < 0.1
    # The target: at rest within the stopping time as without load plus 50 ms.
    assert late_idle <= 0.05
    assert late_loaded <= max(late_idle, 0.0) + 0.05


def test_a_full_planning_queue_is_refused_at_once_as_busy(stack) -> None:
    # Five maximum-size plan queries at once on a bridge with three places (one planning, two
    # waiting, each for seconds): the two that find no place are refused as busy at once,
    # whichever two they are (on a loaded machine the queries do not arrive in thread order).
    path = heavy_path(arm_q(stack))
    body = json.dumps({"reproduction": path})
    answers: list[tuple[float, dict | None, str | None]] = []

    def one() -> None:
        t0 = time.monotonic()
        _, doc, encoding = raw_query(stack, "plan", body)
        answers.append((time.monotonic() - t0, doc, encoding))

    threads = [threading.Thread(target=one) for _ in range(5)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    busy = [(dt, enc) for dt, doc, enc in answers if doc and doc["type"].endswith("/busy")]
    # the other three are planned (the third, after two plans of seconds each, may pass the
    # bridge's 10 s plan timeout on a loaded machine: refused as such, never as busy)
    others = [doc for _, doc, _ in answers if not (doc and doc["type"].endswith("/busy"))]
    assert len(busy) == 2 and len(others) == 3, answers
    assert all(doc is None or doc["type"].endswith("/plan-timeout") for doc in others), others
    for dt, encoding in busy:
        assert dt < 1.0
        assert encoding is not None and encoding.startswith("application/problem+json")


def test_a_path_over_the_node_limit_is_refused_with_its_count(stack) -> None:
    _, doc, encoding = raw_query(stack, "plan", {"reproduction": heavy_path(arm_q(stack), 20_001)})
    assert doc["status"] == 413 and doc["type"].endswith("/too-large"), doc
    assert "20001" in doc["detail"] and "20000" in doc["detail"]
    assert encoding.startswith("application/problem+json")


def test_a_plan_over_the_time_limit_is_refused_and_does_not_block_the_next(module_stacks) -> None:
    quick = module_stacks(bridge_args=("--plan-timeout", "1"))
    q = arm_q(quick)
    t0 = time.monotonic()
    _, doc, _ = raw_query(quick, "plan", {"reproduction": heavy_path(q)})
    assert doc["status"] == 503 and doc["type"].endswith("/plan-timeout"), doc
    assert time.monotonic() - t0 < 2.5
    t1 = time.monotonic()
    _, err, _ = raw_query(quick, "plan", {"reproduction": line(q)})
    assert err is None, err
    assert time.monotonic() - t1 < 1.5, "the next plan waited behind the late one"
