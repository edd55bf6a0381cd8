"""The driver interface the streaming loop talks to, whatever the arm."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from springline.schemas.robot import JointCommand


class DriverError(RuntimeError):
    """The driver cannot reach the arm (library missing, no device, SDK error code)."""


@dataclass(frozen=True)
class StateSample:
    """A joint state as the bridge received it.

    `position` and `velocity` have shape (n_joints,), radians and rad/s; `stamp` is the
    publisher's wall-clock time (s since the epoch), `received` the bridge's monotonic clock.
    """

    position: np.ndarray
    velocity: np.ndarray
    stamp: float
    received: float
    seq: int


class Driver(Protocol):
    """One arm. Calls come from the streaming thread (send, halt) and the server (the rest)."""

    robot: str

    def alive(self) -> bool:
        """True while the arm is reachable (liveliness token present, SDK initialised)."""
        ...

    def state(self) -> StateSample | None:
        """The most recent joint state, or None when none has arrived yet."""
        ...

    def send(self, command: JointCommand) -> None:
        """Send one period's command (already clamped and checked by the bridge)."""
        ...

    def halt(self) -> None:
        """Emergency: zero velocity now and drop anything buffered in the arm."""
        ...

    def close(self) -> None:
        """Release the arm (idempotent)."""
        ...
