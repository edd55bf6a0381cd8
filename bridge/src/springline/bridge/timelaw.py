"""Time law: a jerk-limited, near time-optimal motion along a fixed joint path q(u).

The path is a cubic B-spline (C2, from `springline.bridge.path`); the motion is q(s(t)) with
s(t) a one-dimensional jerk-limited profile, so the joints never leave the path, whatever the
speed. The joint limits become bounds on s through the chain rule (velocity q' s_dot,
acceleration q' s_ddot + q'' s_dot^2, jerk q' s_dddot + 3 q'' s_dot s_ddot + q''' s_dot^3),
with the exact maxima of |q'|, |q''|, |q'''| over each knot interval (q is piecewise cubic).
Intervals of similar speed bound are merged into sections; forward and backward passes
choose the speed at each section boundary (with the exact distance a jerk-limited change of
speed needs); two sections are joined where the speed at their boundary is below both speed
bounds (a ramp runs across it) and one profile through both is faster; a boundary crossed
while the speed keeps rising or falling gets a non-zero path acceleration; and Ruckig plans
each section state to state in one dimension (community edition; its waypoints need a cloud
service). Rest at both ends; the duration depends on the path's geometry, not on how densely
it was sampled. Position limits are checked on the path's exact extrema.

Two laws share that machinery. The checked law (tried first) gives each section loose
bounds (near all of each limit for speeding up and slowing down), computes every joint's
velocity, acceleration and jerk exactly at every millisecond and at every phase start, and
where a limit would be passed lowers the term that passes it in that knot interval (the
tangential share, or the speed bound), until none is. The bounded law (its fallback)
derives each section's bounds from the triangle inequality with fixed shares of each limit
per term, so every limit holds at every instant by construction; it is slower.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import ruckig
from scipy.interpolate import BSpline

from .model import Limits


class TimeLawError(ValueError):
    """A motion the time law refuses, with an index (joint or section) and the reason."""

    def __init__(self, index: int, reason: str) -> None:
        super().__init__(reason)
        self.index = index
        self.reason = reason


@dataclass(frozen=True)
class TimeLawOptions:
    """How the joint limits are shared between the terms of the chain rule.

    Along a curved path part of each joint's acceleration goes to the centripetal term
    q'' s_dot^2 and part of its jerk to q''' s_dot^3 and 3 q'' s_dot s_ddot: `centripetal`,
    `jerk_curvature` and `jerk_cross` are those shares (the rest speeds up and slows down).
    Knot intervals whose speed bounds differ by less than `merge` share a section. A section
    that keeps its speed may give the curvature terms up to `cruise_centripetal` and
    `cruise_jerk` instead (`cruise_rounds` passes over the sections). Those are the shares of
    the bounded law; the checked law (tried first) takes `loose_*` shares for the speed bound
    and starts from `tangential` of each acceleration and jerk limit for speeding up and
    slowing down (lowered per knot interval where the check finds that term past a limit),
    merges at `loose_merge`, and checks the result every `check_dt` against `check_margin` of
    each limit, for at most `check_rounds` rounds.
    """

    centripetal: float = 0.6
    jerk_curvature: float = 0.3
    jerk_cross: float = 0.3
    merge: float = 0.1
    cruise_centripetal: float = 0.95
    cruise_jerk: float = 0.9
    cruise_rounds: int = 3
    loose_centripetal: float = 0.99
    loose_jerk: float = 0.97
    tangential: float = 0.95
    loose_merge: float = 0.2
    check_dt: float = 1e-3
    check_margin: float = 0.995
    check_rounds: int = 25


@dataclass(frozen=True)
class Profile1D:
    """s(t) on one section: Ruckig's constant-jerk phases (start times, state at each start)."""

    breaks: np.ndarray  # phase start times, absolute (k + 1,), the last = the section's end
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray


class PathMotion:
    """One motion along a B-spline joint path: q(s(t)), at rest at both ends."""

    def __init__(self, spline: BSpline, profiles: list[Profile1D]) -> None:
        self.spline = spline
        self.d1, self.d2, self.d3 = (spline.derivative(k) for k in (1, 2, 3))
        self.breaks = np.concatenate([profiles[0].breaks[:1]] + [pr.breaks[1:] for pr in profiles])
        self.p = np.concatenate([pr.p for pr in profiles])
        self.v = np.concatenate([pr.v for pr in profiles])
        self.a = np.concatenate([pr.a for pr in profiles])
        self.j = np.concatenate([pr.j for pr in profiles])
        self.duration = float(self.breaks[-1])
        self.u_end = float(spline.t[-1])

    def s(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Path parameter and its first three time derivatives at times `t` (clamped)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, len(self.p) - 1)
        tau = t - self.breaks[i]
        j, a, v, p = self.j[i], self.a[i], self.v[i], self.p[i]
        s = p + tau * (v + tau * (a / 2 + tau * j / 6))
        sd = v + tau * (a + tau * j / 2)
        return np.clip(s, 0.0, self.u_end), np.maximum(sd, 0.0), a + tau * j, j

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """Joint position, velocity, acceleration and jerk at times `t` (each (m, n_joints))."""
        s, sd, sdd, sddd = self.s(np.atleast_1d(t))
        d1, d2, d3 = self.d1(s), self.d2(s), self.d3(s)
        q = self.spline(s)
        v = d1 * sd[:, None]
        a = d2 * (sd**2)[:, None] + d1 * sdd[:, None]
        jerk = d3 * (sd**3)[:, None] + 3 * d2 * (sd * sdd)[:, None] + d1 * sddd[:, None]
        return q, v, a, jerk


class JointTrajectory:
    """A sequence of path motions played one after the other (the approach, then the path)."""

    def __init__(self, motions: list[PathMotion]) -> None:
        if not motions:
            raise ValueError("a trajectory needs at least one motion")
        self.motions = motions
        self.offsets = np.concatenate([[0.0], np.cumsum([m.duration for m in motions])])
        self.start = np.asarray(motions[0].spline(0.0), dtype=float)
        self.end = np.asarray(motions[-1].spline(motions[-1].u_end), dtype=float)

    @property
    def duration(self) -> float:
        """Total duration (s)."""
        return float(self.offsets[-1])

    @property
    def dofs(self) -> int:
        """Number of joints."""
        return len(self.start)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """Position, velocity, acceleration, jerk at times `t` (m,), each (m, n_joints)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = [np.empty((len(t), self.dofs)) for _ in range(4)]
        which = np.clip(
            np.searchsorted(self.offsets, t, side="right") - 1, 0, len(self.motions) - 1
        )
        for k, motion in enumerate(self.motions):
            mask = which == k
            if np.any(mask):
                for o, val in zip(out, motion.evaluate(t[mask] - self.offsets[k]), strict=True):
                    o[mask] = val
        return tuple(out)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) at time `t`, clamped into [0, duration]."""
        k = min(bisect.bisect_right(self.offsets, t) - 1, len(self.motions) - 1)
        q, v, a, _ = self.motions[max(k, 0)].evaluate(np.array([t - self.offsets[max(k, 0)]]))
        return q[0], v[0], a[0]

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Sampled every `dt` from 0, plus the end: t (m,), q, v, a (m, n_joints)."""
        ts = np.append(np.arange(0.0, self.duration, dt), self.duration)
        q, v, a, _ = self.evaluate(ts)
        return ts, q, v, a

    def extrema(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint minimum and maximum position over the whole trajectory (exact)."""
        bounds = [spline_extrema(m.spline) for m in self.motions]
        return np.min([b[0] for b in bounds], axis=0), np.max([b[1] for b in bounds], axis=0)


def spline_extrema(spline: BSpline) -> tuple[np.ndarray, np.ndarray]:
    """Exact per-joint min and max of a cubic B-spline over its domain (knots, roots of q')."""
    knots = np.unique(spline.t)
    x0, x1 = knots[:-1], knots[1:]
    at_knots = spline(knots)
    lo, hi = at_knots.min(axis=0), at_knots.max(axis=0)
    d1 = spline.derivative(1)
    # q' is quadratic on each interval: q'(x0 + h w) = a2 w^2 + a1 w + f0 for w in [0, 1].
    f0, fm, f1 = d1(x0), d1(0.5 * (x0 + x1)), d1(x1)
    h = (x1 - x0)[:, None]
    a2 = 2 * (f0 - 2 * fm + f1)
    a1 = -3 * f0 + 4 * fm - f1
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = np.sqrt(np.maximum(a1**2 - 4 * a2 * f0, 0.0))
        roots = ((-a1 + disc) / (2 * a2), (-a1 - disc) / (2 * a2), -f0 / a1)
    for w in roots:
        ok = np.isfinite(w) & (w > 0) & (w < 1)
        for j in np.flatnonzero(ok.any(axis=0)):
            x = x0[ok[:, j]] + h[ok[:, j], 0] * w[ok[:, j], j]
            col = spline(x)[:, j]
            lo[j], hi[j] = min(lo[j], col.min()), max(hi[j], col.max())
    return lo, hi


class Maxima(NamedTuple):
    """A spline's distinct knots (k + 1,) and, per knot interval, the exact maxima of |q'|,
    |q''| and |q'''| per joint (each (k, n_joints))."""

    knots: np.ndarray
    q1: np.ndarray
    q2: np.ndarray
    q3: np.ndarray


def interval_maxima(spline: BSpline) -> Maxima:
    """Knots (k+1,) and, per knot interval, exact max |q'|, |q''|, |q'''| per joint (k, n)."""
    knots = np.unique(spline.t)
    x0, x1 = knots[:-1], knots[1:]
    mid = 0.5 * (x0 + x1)
    d1, d2, d3 = (spline.derivative(k) for k in (1, 2, 3))
    g0, g1 = d2(x0), d2(x1)  # q'' is linear on each interval
    q2 = np.maximum(np.abs(g0), np.abs(g1))
    q3 = np.abs(d3(mid))
    f0, f1 = d1(x0), d1(x1)
    q1 = np.maximum(np.abs(f0), np.abs(f1))
    # The vertex of the quadratic q' where q'' changes sign inside the interval.
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(g0 * g1 < 0, g0 / (g0 - g1), 0.0)
    h = (x1 - x0)[:, None]
    fv = f0 + g0 * h * w + 0.5 * (g1 - g0) * h * w**2
    q1 = np.maximum(q1, np.abs(fv))
    return Maxima(knots, q1, q2, q3)


def plan_motion(
    spline: BSpline, limits: Limits, options: TimeLawOptions | None = None
) -> PathMotion:
    """Time-parameterise the joint path `spline` under `limits`, at rest at both ends.

    Raises `TimeLawError` when the path leaves the position limits or a section cannot be
    planned.
    """
    opts = options or TimeLawOptions()
    lo, hi = spline_extrema(spline)
    for j in range(len(lo)):
        if lo[j] < limits.lower[j] or hi[j] > limits.upper[j]:
            raise TimeLawError(
                j,
                f"joint {j + 1} would reach [{lo[j]:.4f}, {hi[j]:.4f}] rad, outside its limits "
                f"[{limits.lower[j]:.4f}, {limits.upper[j]:.4f}]",
            )
    maxima = interval_maxima(spline)
    try:
        return _checked_motion(spline, maxima, limits, opts)
    except _NotConverged:
        return _bounded_motion(spline, maxima, limits, opts)


class _NotConverged(Exception):
    """The checked law found no profile within its rounds (the bounded law takes over)."""


def _checked_motion(
    spline: BSpline, maxima: Maxima, limits: Limits, opts: TimeLawOptions
) -> PathMotion:
    """Near the limits, checked: loose shares per term, every joint's velocity, acceleration
    and jerk computed exactly at every millisecond and at every phase start of the profile.
    Where one passes `check_margin` of its limit, the term that passes it is lowered in that
    knot interval and its neighbours: the share of the acceleration (or jerk) limit left for
    speeding up and slowing down when the tangential term q' s_ddot (or q' s_dddot) is the
    larger part, else the speed bound, by what the excess asks (linearly, or by the square or
    cube root), and again until no limit is passed."""
    knots, q1, q2, q3 = maxima
    with np.errstate(divide="ignore"):
        base = _speed_bounds(q1, q2, q3, limits, opts.loose_centripetal, opts.loose_jerk)
        acc0 = np.min(limits.acceleration / q1, axis=1)
        jerk0 = np.min(limits.jerk / q1, axis=1)
    acc0 = np.where(np.isfinite(acc0), acc0, 1e3)
    jerk0 = np.where(np.isfinite(jerk0), jerk0, 1e3)
    n = len(base)
    scale = np.ones(n)
    share_a = np.full(n, opts.tangential)
    share_j = np.full(n, opts.tangential)
    dt = 4 * opts.check_dt  # coarse while searching; the answer is checked at check_dt
    for _ in range(opts.check_rounds):
        speed, acc, jerk = base * scale, acc0 * share_a, jerk0 * share_j
        sections = _sections(speed, opts.loose_merge)
        bounds = [
            (float(speed[a:b].min()), float(acc[a:b].min()), float(jerk[a:b].min()))
            for a, b in sections
        ]
        motion = _motion(spline, knots, sections, bounds)
        check = _limit_check(motion, limits, dt, opts.check_margin)
        if check is None and dt == opts.check_dt:
            return motion
        if check is None:
            dt = opts.check_dt
            check = _limit_check(motion, limits, dt, opts.check_margin)
            if check is None:
                return motion
        s_bad, worst, term = check
        cell = np.clip(np.searchsorted(knots, s_bad, side="right") - 1, 0, n - 1)
        need = opts.check_margin / worst
        for which, root, factor_of in (
            (_SPEED_V, _linear, scale),
            (_SPEED_A, np.sqrt, scale),
            (_SPEED_J, np.cbrt, scale),
            (_TANGENT_A, _linear, share_a),
            (_TANGENT_J, _linear, share_j),
        ):
            pick = term == which
            if not np.any(pick):
                continue
            step = root(need[pick])
            factor = np.ones(n)
            np.minimum.at(factor, cell[pick], np.minimum(step, 0.97))
            factor = np.minimum(factor, np.minimum(np.r_[factor[1:], 1.0], np.r_[1.0, factor[:-1]]))
            factor_of *= factor
    raise _NotConverged


def _linear(x: np.ndarray) -> np.ndarray:
    """The factor a term that scales linearly needs (the velocity, a tangential share)."""
    return x


_SPEED_V, _SPEED_A, _SPEED_J, _TANGENT_A, _TANGENT_J = range(5)
"""What a sample past a limit asks to lower: the speed (for the velocity, the centripetal
acceleration or the curvature jerk terms) or the tangential share of acceleration or jerk."""


def _limit_check(
    motion: PathMotion, limits: Limits, dt: float, margin: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Every `dt` and at every phase start: None when all joints stay within `margin` of each
    limit, else, at the samples past it, the path parameter, the worst ratio to a limit and
    which term to lower (`_SPEED_*` or `_TANGENT_*`)."""
    t = np.union1d(np.append(np.arange(0.0, motion.duration, dt), motion.duration), motion.breaks)
    s, sd, sdd, sddd = motion.s(t)
    d1, d2, d3 = motion.d1(s), motion.d2(s), motion.d3(s)
    sd2, sdsdd = sd * sd, 3 * sd * sdd
    # ratios to the limits, (samples, velocity / acceleration / jerk, joint): one reduction
    ratio = np.empty((len(t), 3, d1.shape[1]))
    ratio[:, 0] = np.abs(d1 * sd[:, None]) / limits.velocity
    ratio[:, 1] = np.abs(d2 * sd2[:, None] + d1 * sdd[:, None]) / limits.acceleration
    jerk = d3 * (sd2 * sd)[:, None] + d2 * sdsdd[:, None] + d1 * sddd[:, None]
    ratio[:, 2] = np.abs(jerk) / limits.jerk
    flat = ratio.reshape(len(t), -1)
    which = np.argmax(flat, axis=1)
    worst = flat[np.arange(len(t)), which]
    bad = np.flatnonzero(worst > margin)
    if len(bad) == 0:
        return None
    kind, joint = np.divmod(which[bad], d1.shape[1])  # kind: 0 velocity, 1 acceleration, 2 jerk
    q1, q2, q3 = d1[bad, joint], d2[bad, joint], d3[bad, joint]
    tangent_a = np.abs(q1 * sdd[bad]) > np.abs(q2 * sd2[bad])
    tangent_j = np.abs(q1 * sddd[bad]) > np.abs(q3 * sd2[bad] * sd[bad] + q2 * sdsdd[bad])
    term = np.select(
        [kind == 0, (kind == 1) & tangent_a, kind == 1, tangent_j],
        [_SPEED_V, _TANGENT_A, _SPEED_A, _TANGENT_J],
        _SPEED_J,
    )
    return s[bad], worst[bad], term


def _bounded_motion(
    spline: BSpline, maxima: Maxima, limits: Limits, opts: TimeLawOptions
) -> PathMotion:
    """Within the limits by construction: fixed shares per term, each section's bounds from
    the triangle inequality (at every instant). Slower; the fallback of the checked law."""
    knots, q1, q2, q3 = maxima
    speed = _speed_bounds(q1, q2, q3, limits, opts.centripetal, opts.jerk_curvature)
    cruise = _speed_bounds(q1, q2, q3, limits, opts.cruise_centripetal, opts.cruise_jerk)
    sections = _sections(speed, opts.merge)
    maxima = [(q1[a:b].max(0), q2[a:b].max(0), q3[a:b].max(0)) for a, b in sections]
    bounds = [
        _section_limits(float(speed[a:b].min()), *m, limits, opts)
        for (a, b), m in zip(sections, maxima, strict=True)
    ]
    edges = np.array([knots[a] for a, _ in sections] + [knots[-1]])
    lengths = np.diff(edges)
    w = _boundary_speeds(lengths, bounds)
    # A section entered and left at full speed needs little acceleration: give its curvature
    # terms more of the limits (a higher speed bound), as far as it can still reach that speed
    # from its boundary speeds and come back within its length.
    for _ in range(opts.cruise_rounds):
        changed = False
        for k, ((a, b), m) in enumerate(zip(sections, maxima, strict=True)):
            v_hi = float(cruise[a:b].min())
            for v in np.geomspace(v_hi, bounds[k][0], 6)[:-1]:
                cand = _section_limits(float(v), *m, limits, opts)
                need = ramp_distance(w[k], cand[0], cand[1], cand[2]) + ramp_distance(
                    cand[0], w[k + 1], cand[1], cand[2]
                )
                if v > bounds[k][0] * (1 + 1e-6) and need <= lengths[k]:
                    bounds[k], changed = cand, True
                    break
        if not changed:
            break
        w = _boundary_speeds(lengths, bounds)
    return _motion(spline, knots, sections, bounds, w)


def _motion(
    spline: BSpline,
    knots: np.ndarray,
    sections: list[tuple[int, int]],
    bounds: list[tuple[float, float, float]],
    w: np.ndarray | None = None,
) -> PathMotion:
    """The profile through the sections: boundary speeds (unless given), sections joined
    where the speed keeps rising or falling across their boundary, then Ruckig."""
    edges = np.array([knots[a] for a, _ in sections] + [knots[-1]])
    if w is None:
        w = _boundary_speeds(np.diff(edges), bounds)
    edges, w, bounds = _join_ramps(edges, w, bounds)
    acc = _boundary_accelerations(edges, w, bounds)
    profiles: list[Profile1D] = []
    t = 0.0
    for k, (vmax, amax, jmax) in enumerate(bounds):
        prof = _section_profile(
            k, edges[k], edges[k + 1], w[k], w[k + 1], vmax, amax, jmax, t, acc[k], acc[k + 1]
        )
        profiles.append(prof)
        t = float(prof.breaks[-1])
    return PathMotion(spline, profiles)


def _join_ramps(
    edges: np.ndarray, w: np.ndarray, bounds: list[tuple[float, float, float]]
) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float, float]]]:
    """Join two neighbouring sections (under the lower of each bound) where the speed at
    their boundary is below both speed bounds, and so set by what a ramp can reach: each
    section ends at zero path acceleration, so a ramp across a boundary stops accelerating
    there. Joined when one Ruckig profile through both is faster than the two."""
    edges, w, bounds = list(edges), list(w), list(bounds)
    times = [
        _duration(edges[k], edges[k + 1], w[k], w[k + 1], *bounds[k]) for k in range(len(bounds))
    ]
    k = 1
    while k < len(bounds):
        (v0, a0, j0), (v1, a1, j1) = bounds[k - 1], bounds[k]
        joined = (min(v0, v1), min(a0, a1), min(j0, j1))
        if w[k] < (1 - 1e-6) * joined[0] and max(w[k - 1], w[k + 1]) <= joined[0]:
            t = _duration(edges[k - 1], edges[k + 1], w[k - 1], w[k + 1], *joined)
            if t < times[k - 1] + times[k]:
                del edges[k], w[k], bounds[k], times[k]
                bounds[k - 1], times[k - 1] = joined, t
                continue
        k += 1
    return np.array(edges), np.array(w), bounds


ACCELERATION_STEPS = (1.0, 0.5, 0.25)
"""Fractions of the lower acceleration bound tried at a section boundary crossed while
speeding up or slowing down."""


def _boundary_accelerations(
    edges: np.ndarray, w: np.ndarray, bounds: list[tuple[float, float, float]]
) -> np.ndarray:
    """Path acceleration at each section boundary (zero at both ends): where the speed keeps
    rising (or falling) across a boundary, the largest of `ACCELERATION_STEPS` x the lower
    acceleration bound (negative when falling) with which Ruckig plans both neighbours (no
    brake phase) and their time shrinks; zero elsewhere, a boundary at a time, in order."""
    n = len(bounds)
    acc = np.zeros(n + 1)
    times = [_duration(edges[k], edges[k + 1], w[k], w[k + 1], *bounds[k]) for k in range(n)]
    for k in range(1, n):
        rising = w[k - 1] < w[k] < bounds[k][0] * (1 - 1e-6)
        falling = w[k + 1] < w[k] < bounds[k - 1][0] * (1 - 1e-6)
        if rising == falling:
            continue
        sign = 1.0 if rising else -1.0
        top = min(bounds[k - 1][1], bounds[k][1])
        for f in ACCELERATION_STEPS:
            a = sign * f * top
            t0 = _duration(edges[k - 1], edges[k], w[k - 1], w[k], *bounds[k - 1], acc[k - 1], a)
            t1 = _duration(edges[k], edges[k + 1], w[k], w[k + 1], *bounds[k], a, 0.0)
            if t0 + t1 < times[k - 1] + times[k] - 1e-9:
                acc[k], times[k - 1], times[k] = a, t0, t1
                break
    return acc


def _duration(
    u0: float,
    u1: float,
    w0: float,
    w1: float,
    vmax: float,
    amax: float,
    jmax: float,
    a0: float = 0.0,
    a1: float = 0.0,
) -> float:
    """Duration of Ruckig's profile for one section (inf when it cannot plan it)."""
    traj = _ruckig(u0, u1, w0, w1, vmax, amax, jmax, a0, a1)
    return math.inf if traj is None else float(traj.duration)


def _speed_bounds(
    q1: np.ndarray,
    q2: np.ndarray,
    q3: np.ndarray,
    limits: Limits,
    centripetal: float,
    jerk_curvature: float,
) -> np.ndarray:
    """Per knot interval, the largest path speed leaving every joint its share of each limit."""
    with np.errstate(divide="ignore"):
        by_v = limits.velocity / q1
        by_a = np.sqrt(centripetal * limits.acceleration / q2)
        by_j = np.cbrt(jerk_curvature * limits.jerk / q3)
    bound = np.minimum(np.minimum(by_v, by_a), by_j).min(axis=1)
    return np.where(np.isfinite(bound), bound, 1e3)


def _sections(speed: np.ndarray, merge: float) -> list[tuple[int, int]]:
    """Runs of consecutive intervals whose speed bounds stay within a factor 1 + merge."""
    out: list[tuple[int, int]] = []
    start, lo, hi = 0, speed[0], speed[0]
    for i in range(1, len(speed)):
        lo2, hi2 = min(lo, speed[i]), max(hi, speed[i])
        if hi2 > (1.0 + merge) * lo2:
            out.append((start, i))
            start, lo2, hi2 = i, speed[i], speed[i]
        lo, hi = lo2, hi2
    out.append((start, len(speed)))
    return out


def _section_limits(
    v: float,
    q1: np.ndarray,
    q2: np.ndarray,
    q3: np.ndarray,
    limits: Limits,
    opts: TimeLawOptions,
) -> tuple[float, float, float]:
    """Speed, acceleration and jerk bounds on s that keep every joint within its limits.

    |q' s_ddot + q'' s_dot^2| <= a holds when s_ddot <= (a - |q''| v^2) / |q'|; the jerk bound
    is what the curvature terms leave (s_ddot capped so that the cross term 3 q'' s_dot s_ddot
    takes at most `jerk_cross` of the jerk limit).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        acc = np.where(q1 > 0, (limits.acceleration - q2 * v * v) / q1, np.inf)
        cross = np.where(q2 > 0, opts.jerk_cross * limits.jerk / (3 * q2 * max(v, 1e-12)), np.inf)
        amax = float(np.min(np.minimum(acc, cross)))
        left = limits.jerk - q3 * v**3 - 3 * q2 * v * amax
        jmax = float(np.min(np.where(q1 > 0, left / q1, np.inf)))
    if not (math.isfinite(amax) and math.isfinite(jmax)):  # a point in joint space: no motion
        amax = jmax = 1.0
    return v, max(amax, 1e-9), max(jmax, 1e-9)


def ramp_distance(v0: float, v1: float, amax: float, jmax: float) -> float:
    """Distance a jerk-limited change of speed from v0 to v1 needs (zero acceleration at both
    ends): the profile is symmetric, so it covers the mean speed times its duration."""
    dv = abs(v1 - v0)
    duration = 2 * math.sqrt(dv / jmax) if dv <= amax * amax / jmax else dv / amax + amax / jmax
    return 0.5 * (v0 + v1) * duration


def _reach(v0: float, length: float, vmax: float, amax: float, jmax: float) -> float:
    """Largest speed <= vmax that a section of `length` can change v0 into (either way): the
    inverse of `ramp_distance` in closed form (a cubic below full acceleration, a quadratic
    above)."""
    if v0 >= vmax or ramp_distance(v0, vmax, amax, jmax) <= length:
        return vmax
    if ramp_distance(v0, v0 + amax * amax / jmax, amax, jmax) >= length:
        # (2 v0 + x^2) x / sqrt(jmax) = length with x = sqrt(dv): x^3 + 2 v0 x - c = 0
        p, c = 2.0 * v0, length * math.sqrt(jmax)
        big = math.cbrt(c / 2 + math.sqrt((c / 2) ** 2 + (p / 3) ** 3))
        x = big - p / (3 * big)  # Cardano, the second cube root as -p / (3 big): no cancellation
        dv = x * x
    else:
        # (v0 + dv / 2) (dv / amax + amax / jmax) = length, a quadratic in dv
        qa, qb = 0.5 / amax, v0 / amax + 0.5 * amax / jmax
        qc = v0 * amax / jmax - length
        dv = (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    v = min(v0 + max(dv, 0.0), vmax)
    for _ in range(8):  # rounding: step back until the ramp fits
        if v <= v0 or ramp_distance(v0, v, amax, jmax) <= length:
            return v
        v = v0 + (v - v0) * (1 - 1e-10)
    lo, hi = v0, v  # not expected: bisection, as before the closed form
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ramp_distance(v0, mid, amax, jmax) <= length else (lo, mid)
    return lo


def _boundary_speeds(lengths: np.ndarray, bounds: list[tuple[float, float, float]]) -> np.ndarray:
    """Path speed at each section boundary: at rest at both ends, within both neighbours'
    speed bounds, and changeable within each section (a forward, then a backward pass)."""
    n = len(bounds)
    w = np.zeros(n + 1)
    for k in range(1, n):
        w[k] = min(bounds[k - 1][0], bounds[k][0])
    margin = 1.0 - 1e-9
    for k in range(n):
        v, a, j = bounds[k]
        w[k + 1] = min(w[k + 1], _reach(w[k], lengths[k] * margin, v, a, j))
    for k in range(n - 1, -1, -1):
        v, a, j = bounds[k]
        w[k] = min(w[k], _reach(w[k + 1], lengths[k] * margin, v, a, j))
    return w


def _section_profile(
    k: int,
    u0: float,
    u1: float,
    w0: float,
    w1: float,
    vmax: float,
    amax: float,
    jmax: float,
    t0: float,
    a0: float = 0.0,
    a1: float = 0.0,
) -> Profile1D:
    """Ruckig in one dimension: from (u0, w0, a0) to (u1, w1, a1), never backwards."""
    try:
        traj = _ruckig(u0, u1, w0, w1, vmax, amax, jmax, a0, a1, strict=True)
    except ruckig.RuckigError as exc:
        raise TimeLawError(k, f"section {k}: {exc}") from exc
    if traj is None:
        raise TimeLawError(k, f"section {k}: Ruckig could not plan it")
    prof = traj.profiles[0][0]
    if prof.brake.duration > 0 or prof.accel.duration > 0:
        raise TimeLawError(k, f"section {k}: its start lies outside the section's limits")
    dur = np.array(prof.t, dtype=float)
    idx = np.flatnonzero(dur > 0)
    if len(idx) == 0:  # a section of zero length
        idx = np.array([0])
    starts = t0 + np.concatenate([[0.0], np.cumsum(dur)])
    return Profile1D(
        np.append(starts[idx], t0 + float(traj.duration)),
        np.array(prof.p[:7])[idx],
        np.array(prof.v[:7])[idx],
        np.array(prof.a[:7])[idx],
        np.array(prof.j)[idx],
    )


def _ruckig(
    u0: float,
    u1: float,
    w0: float,
    w1: float,
    vmax: float,
    amax: float,
    jmax: float,
    a0: float = 0.0,
    a1: float = 0.0,
    strict: bool = False,
) -> ruckig.Trajectory | None:
    """Ruckig's trajectory from (u0, w0, a0) to (u1, w1, a1) under the bounds, or None when it
    finds none or only through a brake phase (Ruckig's own errors raise only when `strict`)."""
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [u0], [w0], [a0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [u1], [w1], [a1]
    inp.max_velocity, inp.min_velocity = [vmax], [0.0]
    inp.max_acceleration, inp.max_jerk = [amax], [jmax]
    traj = ruckig.Trajectory(1)
    try:
        ok = _OTG.calculate(inp, traj) == ruckig.Result.Working
    except ruckig.RuckigError:
        if strict:
            raise
        return None
    if ok and not strict:
        prof = traj.profiles[0][0]
        ok = prof.brake.duration <= 0 and prof.accel.duration <= 0
    return traj if ok else None


_OTG = ruckig.Ruckig(1)
