"""Plausibility of joint states without access control: who may move the bridge's idea of the arm.

A state is refused when its stamp lies more than `future` seconds ahead of this clock, or when
its `seq` jumps further than `max_rate` x elapsed + `margin` past the last accepted one (a
forged `seq: 2**62` would otherwise shut out the real robot until a restart). A robot that
restarted without its liveliness going (seq back to a small number) is accepted once
`confirm` consecutive states continue one another: one forged message never does that.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .drivers.base import StateSample

FUTURE_S = 1.0
"""A state stamped more than this far ahead of the bridge's wall clock is refused (s)."""
MAX_STATE_RATE_HZ = 1000.0
"""The fastest state stream a robot is assumed to publish (Hz)."""
SEQ_MARGIN = 100
"""seq numbers allowed on top of rate x elapsed (jitter, a burst after a stall)."""


@dataclass
class StateGate:
    """Decides, state by state, whether a received joint state is accepted; counts refusals."""

    future: float = FUTURE_S
    max_rate: float = MAX_STATE_RATE_HZ
    margin: int = SEQ_MARGIN
    confirm: int = 3
    rejected: int = 0
    reasons: dict[str, int] = field(default_factory=dict)
    _last: StateSample | None = None
    _candidate: list[StateSample] = field(default_factory=list)

    def reset(self) -> None:
        """Forget the stream (the robot's liveliness went or came): the next state is accepted."""
        self._last, self._candidate = None, []

    def admit(self, s: StateSample, wall_now: float) -> bool:
        """True when `s` (received at `s.received`, monotonic) is accepted as the latest state."""
        if s.stamp > wall_now + self.future:
            return self._reject("future stamp")
        last = self._last
        if last is None or self._follows(last, s):
            self._last, self._candidate = s, []
            return True
        if self._candidate and self._follows(self._candidate[-1], s):
            self._candidate.append(s)
        else:
            self._candidate = [s]
        if len(self._candidate) >= self.confirm:  # a consistent new stream: a restarted robot
            self._last, self._candidate = s, []
            return True
        return self._reject("seq jump" if s.seq > last.seq else "old seq")

    def _follows(self, prev: StateSample, s: StateSample) -> bool:
        """`s` can follow `prev` from one publisher: seq up by at most rate x elapsed + margin."""
        elapsed = max(s.received - prev.received, 0.0)
        return prev.seq < s.seq <= prev.seq + self.max_rate * elapsed + self.margin

    def _reject(self, reason: str) -> bool:
        self.rejected += 1
        self.reasons[reason] = self.reasons.get(reason, 0) + 1
        return False
