"""The bridge's plausibility gate on joint states: forged future stamps and seq jumps are refused,
a real stream (and a robot that restarted) is accepted."""

from __future__ import annotations

import numpy as np

from springline.bridge.drivers.base import StateSample
from springline.bridge.plausibility import StateGate

NOW = 1.8e9


def state(seq: int, received: float, stamp: float | None = None) -> StateSample:
    z = np.zeros(7)
    return StateSample(z, z, NOW + received if stamp is None else stamp, received, seq)


def test_a_steady_stream_is_accepted() -> None:
    gate = StateGate()
    assert all(gate.admit(state(100 + k, 0.01 * k), NOW + 0.01 * k) for k in range(50))
    assert gate.rejected == 0


def test_future_stamp_and_huge_seq_are_refused_and_do_not_shut_out_the_robot() -> None:
    gate = StateGate()
    assert gate.admit(state(10, 0.0), NOW)
    assert not gate.admit(state(11, 0.005, stamp=1e12), NOW)
    assert not gate.admit(state(4611686018427387904, 0.006), NOW)
    assert gate.admit(state(11, 0.01), NOW + 0.01)  # the real robot carries on
    assert gate.rejected == 2 and gate.reasons == {"future stamp": 1, "seq jump": 1}


def test_a_restarted_robot_is_accepted_after_a_few_consistent_states() -> None:
    gate = StateGate()
    for k in range(5):
        assert gate.admit(state(5000 + k, 0.01 * k), NOW)
    wall = NOW + 1.0
    assert not gate.admit(state(1, 1.0), wall)  # restarted: seq from 1 (one forged state alike)
    assert not gate.admit(state(2, 1.01), wall)
    assert gate.admit(state(3, 1.02), wall)  # three that follow one another: a new stream
    assert gate.admit(state(4, 1.03), wall)


def test_reset_accepts_the_next_state_at_once() -> None:
    gate = StateGate()
    assert gate.admit(state(5000, 0.0), NOW)
    gate.reset()  # liveliness DELETE
    assert gate.admit(state(1, 0.5), NOW)
