"""Checks every outgoing command must pass, and the same checks on the robot side.

The bridge clamps (velocity within its limit, velocity change within the acceleration limit
over one period, predicted position inside the joint limits) and refuses non-finite values;
the mock robot re-checks and refuses what would break a limit instead of executing it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import Limits


class UnsafeCommand(ValueError):
    """A command that must not be sent or executed (non-finite, beyond a limit)."""


@dataclass(frozen=True)
class Clamp:
    """The velocity to send and how many joints had to be clamped to get it."""

    velocity: np.ndarray
    clamped: int


def clamp_velocity(
    velocity: np.ndarray,
    previous: np.ndarray,
    position: np.ndarray,
    limits: Limits,
    period: float,
    margin: float = 0.005,
) -> Clamp:
    """Clamp a velocity command (shape (n_joints,)) for one period of length `period` (s).

    |v| <= velocity limit; |v - previous| <= acceleration limit * period; joints whose predicted
    position `position + v * period` would leave [lower + margin, upper - margin] while moving
    outward are stopped. Raises `UnsafeCommand` on NaN or infinite input.
    """
    v = np.asarray(velocity, dtype=float)
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(position))):
        raise UnsafeCommand("non-finite velocity or position")
    out = np.clip(v, -limits.velocity, limits.velocity)
    dv = limits.acceleration * period
    out = np.clip(out, previous - dv, previous + dv)
    out = np.clip(out, -limits.velocity, limits.velocity)
    predicted = position + out * period
    outward = ((predicted > limits.upper - margin) & (out > 0)) | (
        (predicted < limits.lower + margin) & (out < 0)
    )
    out = np.where(outward, 0.0, out)
    clamped = int(np.count_nonzero(np.abs(out - v) > 1e-12))
    return Clamp(out, clamped)


def check_command(
    position: np.ndarray, velocity: np.ndarray, limits: Limits, period: float, tol: float = 1e-6
) -> str | None:
    """Robot-side check of a velocity command from `position`; the reason it breaks, or None."""
    v = np.asarray(velocity, dtype=float)
    if v.shape != limits.velocity.shape:
        return f"expected {limits.velocity.size} velocities, got {v.size}"
    if not np.all(np.isfinite(v)):
        return "non-finite velocity"
    over = np.flatnonzero(np.abs(v) > limits.velocity * (1 + tol) + tol)
    if over.size:
        j = int(over[0])
        return f"joint {j + 1} velocity {v[j]:.4f} rad/s beyond its limit {limits.velocity[j]}"
    predicted = position + v * period
    out = np.flatnonzero(
        ((predicted > limits.upper) & (v > 0)) | ((predicted < limits.lower) & (v < 0))
    )
    if out.size:
        j = int(out[0])
        return f"joint {j + 1} would leave its position limits ({predicted[j]:.4f} rad)"
    return None


def following_violation(
    reference: np.ndarray, measured: np.ndarray, bound: np.ndarray
) -> str | None:
    """The fault message when |reference - measured| passes `bound` (rad, per joint), or None.

    Names the joint (1-based) with the largest error relative to its bound: the arm is not
    doing what it is told (blocked, stalled, a driver that lost it) and must be stopped.
    """
    err = np.abs(np.asarray(reference, dtype=float) - np.asarray(measured, dtype=float))
    if not np.all(np.isfinite(err)):
        return "following error: non-finite measured position"
    ratio = err / bound
    j = int(np.argmax(ratio))
    if ratio[j] <= 1.0:
        return None
    return f"following error: joint {j + 1} at {err[j]:.4f} rad (bound {bound[j]:g} rad)"
