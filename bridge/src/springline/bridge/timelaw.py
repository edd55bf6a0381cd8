"""Time law: a joint path becomes a jerk-limited trajectory through every waypoint (Ruckig).

Ruckig's community edition plans state to state only (its waypoint feature calls a cloud
service that must not be used, ROBOTICS.md 2.2) and ignores position limits. So the path is
cut into segments, each an independent state-to-state Ruckig trajectory from waypoint i at
(q_i, v_i, 0) to waypoint i+1 at (q_{i+1}, v_{i+1}, 0): velocity, acceleration and jerk limits
hold by construction and the trajectory passes exactly through every waypoint, starting and
ending at rest. The waypoint velocities come from a speed profile along the polyline (forward
and backward passes under a fraction of the velocity and acceleration limits, tangent from the
neighbours, zero on a joint that reverses, reduced at sharp corners): realistic velocities keep
Ruckig from overshooting (ROBOTICS.md 2.3). A segment Ruckig cannot plan is retried with the
robot at rest at its end. Position limits are checked on the whole trajectory afterwards.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np
import ruckig

from .model import Limits


class TimeLawError(ValueError):
    """A trajectory the time law refuses, naming the segment (or waypoint) and the reason."""

    def __init__(self, index: int, reason: str) -> None:
        super().__init__(f"segment {index}: {reason}")
        self.index = index
        self.reason = reason


@dataclass(frozen=True)
class TimeLawOptions:
    """Shaping of the speed profile (not the limits, which Ruckig enforces exactly).

    `velocity_fraction`, `acceleration_fraction` and `jerk_fraction` of the (scaled) limits are
    used to choose the waypoint velocities; the rest is room for Ruckig's transitions.
    """

    velocity_fraction: float = 0.9
    acceleration_fraction: float = 0.5
    jerk_fraction: float = 0.8
    duplicate_tol: float = 1e-9


@dataclass(frozen=True)
class JointTrajectory:
    """A piecewise Ruckig trajectory through `waypoints` (shape (n, n_joints)).

    `times[i]` is when it passes through `waypoints[i]` (duplicates removed);
    `node_times[k]` is when it passes through the k-th input waypoint; `duration == times[-1]`.
    """

    segments: tuple[ruckig.Trajectory, ...]
    times: np.ndarray
    waypoints: np.ndarray
    waypoint_velocities: np.ndarray
    node_times: np.ndarray

    @property
    def duration(self) -> float:
        """Total duration (s)."""
        return float(self.times[-1])

    @property
    def dofs(self) -> int:
        """Number of joints."""
        return int(self.waypoints.shape[1])

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) at time `t`, clamped into [0, duration]."""
        if not self.segments or t >= self.duration:
            z = np.zeros(self.dofs)
            return self.waypoints[-1].copy(), z, z.copy()
        t = max(t, 0.0)
        i = min(bisect.bisect_right(self.times, t) - 1, len(self.segments) - 1)
        p, v, a = self.segments[i].at_time(t - float(self.times[i]))
        return np.array(p), np.array(v), np.array(a)

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Sampled every `dt` from 0, plus the end: t (m,), q, v, a (m, n_joints)."""
        ts = np.arange(0.0, self.duration, dt)
        ts = np.append(ts, self.duration)  # the end itself, exactly
        out = [self.at(float(t)) for t in ts]
        return ts, *(np.array([o[k] for o in out]) for k in range(3))

    def extrema(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint minimum and maximum position over the whole trajectory (exact, Ruckig)."""
        lo = self.waypoints.min(axis=0).copy()
        hi = self.waypoints.max(axis=0).copy()
        for seg in self.segments:
            for j, b in enumerate(seg.position_extrema):
                lo[j] = min(lo[j], b.min)
                hi[j] = max(hi[j], b.max)
        return lo, hi

    def path_deviation(self, dt: float = 0.01) -> float:
        """Largest joint-space distance (rad) of the trajectory from its straight segments."""
        ts, q, _, _ = self.sample(dt)
        return self.deviation_of(ts, q)

    def deviation_of(self, ts: np.ndarray, q: np.ndarray) -> float:
        """Largest distance of samples `q` (shape (m, n_joints)) at times `ts` from the polyline
        segment each falls in (vectorised)."""
        if not self.segments:
            return 0.0
        i = np.clip(np.searchsorted(self.times, ts, side="right") - 1, 0, len(self.segments) - 1)
        a, b = self.waypoints[i], self.waypoints[i + 1]
        d = b - a
        dd = np.einsum("ij,ij->i", d, d)
        s = np.where(dd > 0, np.einsum("ij,ij->i", q - a, d) / np.where(dd > 0, dd, 1.0), 0.0)
        s = np.clip(s, 0.0, 1.0)
        return float(np.max(np.linalg.norm(q - (a + s[:, None] * d), axis=1)))


def plan_trajectory(
    waypoints: np.ndarray, limits: Limits, options: TimeLawOptions | None = None
) -> JointTrajectory:
    """Time-parameterise `waypoints` (shape (n, n_joints), n >= 1) under `limits`.

    Returns a trajectory at rest at both ends through every waypoint. Raises `TimeLawError`
    when Ruckig cannot plan a segment or the trajectory leaves the position limits.
    """
    opts = options or TimeLawOptions()
    w = np.atleast_2d(np.asarray(waypoints, dtype=float))
    if not np.all(np.isfinite(w)):
        raise TimeLawError(0, "waypoints must be finite")
    for i, q in enumerate(w):
        bad = np.flatnonzero((q < limits.lower) | (q > limits.upper))
        if bad.size:
            j = int(bad[0])
            raise TimeLawError(
                i, f"waypoint {i} puts joint {j + 1} at {q[j]:.4f} rad, outside its limits"
            )
    keep = [0] + [
        i for i in range(1, len(w)) if np.max(np.abs(w[i] - w[i - 1])) > opts.duplicate_tol
    ]
    pts = w[keep]
    vel = waypoint_velocities(pts, limits, opts)
    segments: list[ruckig.Trajectory] = []
    seg_times = [0.0]
    expected = segment_times(pts, vel)
    for i in range(len(pts) - 1):
        traj, vel[i + 1] = _segment(i, pts[i], vel[i], pts[i + 1], vel[i + 1], limits, expected[i])
        segments.append(traj)
        seg_times.append(seg_times[-1] + traj.duration)
    # Times of every input waypoint (duplicates share the time of the one kept).
    times = np.empty(len(w))
    k = 0
    for i in range(len(w)):
        if k + 1 < len(keep) and keep[k + 1] == i:
            k += 1
        times[i] = seg_times[k]
    result = JointTrajectory(tuple(segments), np.array(seg_times), pts, vel, times)
    _check_positions(result, limits)
    return result


def segment_times(pts: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Duration of each segment implied by the waypoint speeds (inf for rest-to-rest ones)."""
    length = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    speed = np.linalg.norm(vel, axis=1)
    mean = 0.5 * (speed[:-1] + speed[1:])
    with np.errstate(divide="ignore"):
        return np.where(mean > 0.0, length / mean, np.inf)


def waypoint_velocities(pts: np.ndarray, limits: Limits, opts: TimeLawOptions) -> np.ndarray:
    """Joint velocities (shape (n, n_joints)) at the waypoints: zero at both ends.

    The velocity at waypoint i is `sd_i * h_i`: `h_i` is, joint by joint, the harmonic mean of
    the unit-speed slopes of the two neighbouring segments (as in monotone cubic
    interpolation: zero where the joint reverses, never more than either neighbour absorbs);
    `sd_i` is a path speed (joint-space arc length per second) capped by the velocity fraction,
    by what the jerk limit allows for the change of velocity across each segment
    (|dv| <= j T^2 / 4 with T = L / sd), and by the acceleration fraction through forward and
    backward passes. Velocities consistent with the segment times keep Ruckig from overshooting.
    """
    n, dof = pts.shape
    vel = np.zeros((n, dof))
    if n < 3:
        return vel
    seg = np.diff(pts, axis=0)
    length = np.linalg.norm(seg, axis=1)
    unit = seg / length[:, None]
    vmax = opts.velocity_fraction * limits.velocity
    amax = opts.acceleration_fraction * limits.acceleration
    jmax = opts.jerk_fraction * 0.25 * limits.jerk
    m0, m1 = unit[:-1], unit[1:]
    same = (m0 * m1) > 0.0
    h = np.zeros((n, dof))
    h[1:-1] = np.where(same, 2.0 * m0 * m1 / np.where(same, m0 + m1, 1.0), 0.0)
    dh = np.abs(np.diff(h, axis=0))
    with np.errstate(divide="ignore"):
        cap = np.min(np.where(h != 0.0, vmax / np.abs(h), np.inf), axis=1)
        seg_acc = np.min(np.where(unit != 0.0, amax / np.abs(unit), np.inf), axis=1)
        seg_jerk = np.min(
            np.where(dh > 0.0, np.cbrt(jmax * length[:, None] ** 2 / dh), np.inf), axis=1
        )
    cap[:-1] = np.minimum(cap[:-1], seg_jerk)
    cap[1:] = np.minimum(cap[1:], seg_jerk)
    cap = np.where(np.isfinite(cap), cap, 0.0)
    cap[0] = cap[-1] = 0.0
    sd = cap
    for i in range(n - 1):
        sd[i + 1] = min(sd[i + 1], np.sqrt(sd[i] ** 2 + 2.0 * seg_acc[i] * length[i]))
    for i in range(n - 2, -1, -1):
        sd[i] = min(sd[i], np.sqrt(sd[i + 1] ** 2 + 2.0 * seg_acc[i] * length[i]))
    return np.clip(sd[:, None] * h, -vmax, vmax)


def _segment(
    i: int,
    q0: np.ndarray,
    v0: np.ndarray,
    q1: np.ndarray,
    v1: np.ndarray,
    limits: Limits,
    expected: float,
) -> tuple[ruckig.Trajectory, np.ndarray]:
    """One state-to-state Ruckig segment from (q0, v0, 0) to (q1, v, 0).

    Tries the planned end velocity `v1` first. When the segment comes out much longer than the
    speed profile's `expected` duration (a velocity change the jerk limit cannot make in that
    time forces Ruckig to overshoot and come back), it tries an end velocity whose change from
    `v0` the jerk limit allows within `expected`, then rest. The first acceptable candidate, or
    else the shortest, is used; every candidate honours every limit.
    """
    reach = 0.25 * limits.jerk * expected**2
    candidates = (v1, v0 + np.clip(v1 - v0, -reach, reach) * (v1 * v0 > 0), np.zeros_like(v1))
    best: tuple[ruckig.Trajectory, np.ndarray] | None = None
    for target_v in candidates:
        target_v = np.clip(target_v, -limits.velocity, limits.velocity)
        traj = _calculate(q0, v0, q1, target_v, limits)
        if traj is None:
            continue
        if best is None or traj.duration < best[0].duration:
            best = (traj, target_v)
        if traj.duration <= 1.5 * expected + 0.02:
            return traj, target_v
    if best is None:
        raise TimeLawError(i, "Ruckig could not plan this segment even to rest")
    return best


def _calculate(
    q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray, limits: Limits
) -> ruckig.Trajectory | None:
    """Ruckig state to state (accelerations zero at both ends); None when it cannot."""
    n = len(q0)
    inp = ruckig.InputParameter(n)
    inp.current_position = q0.tolist()
    inp.current_velocity = v0.tolist()
    inp.current_acceleration = [0.0] * n
    inp.target_position = q1.tolist()
    inp.target_velocity = v1.tolist()
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = limits.velocity.tolist()
    inp.max_acceleration = limits.acceleration.tolist()
    inp.max_jerk = limits.jerk.tolist()
    traj = ruckig.Trajectory(n)
    try:
        result = _OTG.get(n) or _OTG.setdefault(n, ruckig.Ruckig(n))
        ok = result.calculate(inp, traj) == ruckig.Result.Working
    except ruckig.RuckigError:
        return None
    return traj if ok else None


_OTG: dict[int, ruckig.Ruckig] = {}


def _check_positions(traj: JointTrajectory, limits: Limits) -> None:
    """Refuse a trajectory whose exact position extrema leave the joint limits (Ruckig won't)."""
    for i, seg in enumerate(traj.segments):
        for j, b in enumerate(seg.position_extrema):
            if b.min < limits.lower[j] or b.max > limits.upper[j]:
                raise TimeLawError(
                    i,
                    f"joint {j + 1} would reach [{b.min:.4f}, {b.max:.4f}] rad, outside its "
                    f"limits [{limits.lower[j]:.4f}, {limits.upper[j]:.4f}]",
                )
