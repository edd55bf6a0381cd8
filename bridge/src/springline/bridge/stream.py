"""The streaming loop: one execution, at a fixed rate on the monotonic clock.

Every period it reads the latest joint state, checks the watchdog, the emergency stop, cancel
and the following error, samples the trajectory, adds position feedback against the reference
at the time the state arrived, clamps and checks the command under the plan's scaled limits,
stamps and numbers it, and sends it. After the trajectory it holds the last node until the tool
has settled there (`done`), or faults when it does not within the settle timeout. A controlled
stop (cancel, lost feedback, following error) ramps the velocity to zero with Ruckig's velocity
interface under the scaled acceleration and jerk limits; an emergency stop sends zero at once
and halts the driver. Progress, tracking error and the period jitter go out as `Status`.
"""

from __future__ import annotations

import itertools
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import ruckig

from springline.schemas.robot import JointCommand, Status

from .drivers.base import Driver, StateSample
from .model import RobotModel
from .planner import PlannedExecution
from .safety import clamp_velocity, following_violation

DEFAULT_FOLLOWING_ERROR = 0.1
"""Default following-error bound (rad, every joint); docs/bridge.md gives the measurements."""


@dataclass(frozen=True)
class StreamOptions:
    """Timing, feedback and supervision of the loop.

    `watchdog` (s): a state older than this stops the motion and faults. `gain` (1/s): position
    feedback on top of the trajectory's velocity. `following_error` (rad): one bound for every
    joint or one per joint on |reference - measured|; past it the motion stops and faults. The
    end of motion waits until the tool is within `settle_tolerance` (m) of the last node, at
    most `settle_timeout` (s), else faults. Statuses go out every `status_every` periods. The
    last `spin` seconds before a tick are busy-waited. With `realtime`, the streaming thread
    asks for real-time scheduling (`raise_priority`) and the interpreter's thread switch
    interval is shortened so that zenoh callback threads cannot hold the GIL for 5 ms.
    """

    watchdog: float = 0.1
    gain: float = 4.0
    following_error: tuple[float, ...] = (DEFAULT_FOLLOWING_ERROR,)
    settle_tolerance: float = 1e-4
    settle_timeout: float = 2.0
    status_every: int = 10
    spin: float = 0.0005
    realtime: bool = True

    def following_bounds(self, n: int) -> np.ndarray:
        """The following-error bound of each of `n` joints (rad)."""
        return following_bounds(self.following_error, n)


def following_bounds(values: tuple[float, ...], n: int) -> np.ndarray:
    """One bound for all `n` joints, or exactly `n` bounds; each finite and positive (rad)."""
    bound = np.asarray(values, dtype=float).ravel()
    if bound.size == 1:
        bound = np.full(n, float(bound[0]))
    if bound.size != n:
        raise ValueError(f"following error needs 1 or {n} values, got {bound.size}")
    if not np.all(np.isfinite(bound) & (bound > 0.0)):
        raise ValueError("following error bounds must be finite and positive (rad)")
    return bound


def parse_following_error(text: str, n: int) -> tuple[float, ...]:
    """`0.05` or a comma list of `n` values (the CLI's form) as a checked tuple of bounds."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise ValueError(f"following error must be numbers in rad: {text!r}") from exc
    following_bounds(values, n)
    return values


@dataclass
class Stop:
    """A controlled stop in progress: the Ruckig ramp, and how the execution ends after it."""

    otg: ruckig.Ruckig
    inp: ruckig.InputParameter
    out: ruckig.OutputParameter
    state: str
    message: str


def wait_until(target: float, spin: float) -> float:
    """Sleep until monotonic time `target` (busy-wait the last `spin` s); return the time."""
    while True:
        now = time.monotonic()
        remaining = target - now
        if remaining <= 0.0:
            return now
        if remaining > spin:
            time.sleep(remaining - spin)


def raise_priority() -> str:
    """Give the calling thread real-time scheduling when allowed (else a better nice value).

    The loop sleeps most of each period, so a real-time class costs the machine nothing but
    keeps other processes (a solver on the other core) from delaying a tick. Returns what was
    obtained: `fifo`, `nice` or `none`.
    """
    import os

    tid = threading.get_native_id()
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(10))
        return "fifo"
    except (AttributeError, PermissionError, OSError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, tid, -10)
        return "nice"
    except (AttributeError, PermissionError, OSError):
        return "none"


def favour_process(nice: int = -10) -> bool:
    """Lower the calling thread's nice value; threads started afterwards inherit it.

    Called before the zenoh session opens, so that zenoh's I/O threads (which carry joint
    states and commands) are not starved by other work on the machine. Returns success.
    """
    import os

    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
        return True
    except (AttributeError, PermissionError, OSError):
        return False


def period_stats(ticks: list[float]) -> tuple[float | None, float | None, float | None]:
    """Median, 99th percentile and largest period (s) between consecutive ticks."""
    if len(ticks) < 2:
        return None, None, None
    d = np.sort(np.diff(np.array(ticks)))
    n = len(d)
    # Nearest-rank percentiles (np.percentile's first call costs ~0.5 s of lazy imports).
    return float(d[(n - 1) // 2]), float(d[max(int(np.ceil(0.99 * n)) - 1, 0)]), float(d[-1])


class Execution:
    """Streams one planned execution to a driver; `run()` blocks until it ends.

    `command_seq` numbers the commands: the bridge passes one counter for all its executions,
    so `seq` counts up per publisher, across executions.
    """

    def __init__(
        self,
        robot: RobotModel,
        driver: Driver,
        planned: PlannedExecution,
        on_status: Callable[[Status], None],
        estop: threading.Event,
        options: StreamOptions | None = None,
        command_seq: Iterator[int] | None = None,
    ) -> None:
        self.robot = robot
        self.driver = driver
        self.planned = planned
        self.on_status = on_status
        self.estop = estop
        self.opts = options or StreamOptions()
        self.execution = planned.plan.execution
        self.period = 1.0 / planned.plan.rate_hz
        self._cancel = threading.Event()
        self._seq = command_seq if command_seq is not None else itertools.count(1)
        self._status_seq = 0
        self.ticks: list[float] = []
        self.final: Status | None = None
        self.commands_sent = 0
        self.clamped = 0
        self.scheduling = "none"
        # Every command is clamped to the plan's limits (the robot's times speed_scale), so a
        # stalled arm is never told to catch up faster than the plan itself was allowed to go.
        self.limits = robot.limits.scaled(planned.plan.speed_scale)
        self.bound = self.opts.following_bounds(robot.nq)
        self._v_prev = np.zeros(robot.nq)

    def cancel(self) -> None:
        """Ask for a controlled stop (the loop acts on it at its next period)."""
        self._cancel.set()

    # -- messages ---------------------------------------------------------------------------

    def _command(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        self.driver.send(
            JointCommand(
                stamp=time.time(),
                seq=next(self._seq),
                execution=self.execution,
                name=self.robot.joint_names,
                position=q.tolist(),
                velocity=v.tolist(),
                acceleration=a.tolist(),
            )
        )
        self.commands_sent += 1

    def _status(
        self, state: str, progress: float, error: float | None, message: str = ""
    ) -> Status:
        self._status_seq += 1
        p50, p99, pmax = period_stats(self.ticks)
        status = Status(
            stamp=time.time(),
            seq=self._status_seq,
            robot=self.driver.robot,
            execution=self.execution,
            state=state,  # type: ignore[arg-type]
            progress=min(max(progress, 0.0), 1.0),
            tracking_error=error,
            message=message,
            estop=self.estop.is_set(),
            period_p50=p50,
            period_p99=p99,
            period_max=pmax,
            commands=self.commands_sent,
        )
        self.on_status(status)
        return status

    # -- the loop ---------------------------------------------------------------------------

    def run(self) -> Status:
        """Stream until done, stopped or faulted; return (and publish) the final status."""
        if self.opts.realtime:
            self.scheduling = raise_priority()
            sys.setswitchinterval(0.0005)
        try:
            return self._run()
        except Exception as exc:  # never leave the arm moving on a bug: halt and report
            self.driver.halt()
            self.final = self._status("fault", 0.0, None, f"internal error: {exc!r}")
            return self.final

    def _run(self) -> Status:
        traj = self.planned.trajectory
        period, opts = self.period, self.opts
        duration = traj.duration
        final_q = traj.at(duration)[0]
        zeros = np.zeros(self.robot.nq)
        q_last = traj.at(0.0)[0]
        t0 = time.monotonic()
        settle_start: float | None = None
        stop: Stop | None = None
        error: float | None = None
        progress = 0.0
        k = 0
        self._status("running", 0.0, None)
        while True:
            now = wait_until(t0 + k * period, opts.spin)
            self.ticks.append(now)
            t = k * period
            state = self.driver.state()
            q_meas = state.position if state is not None else q_last

            if self.estop.is_set():
                self._command(q_meas, zeros, zeros)
                self.driver.halt()
                return self._finish("stopped", progress, error, "emergency stop")
            if not self.driver.alive():
                # told zero all the same: a robot that comes back must not resume a ramp
                self._command(q_meas, zeros, zeros)
                self.driver.halt()
                gone = "robot is gone (liveliness lost)"
                if stop is not None and stop.state == "fault":  # keep the first cause
                    gone = f"{stop.message}; then {gone}"
                return self._finish("fault", progress, error, gone)

            if stop is None:
                stop = self._watchdog_or_cancel(state, now, q_meas)
            if stop is None and settle_start is None and t >= duration:
                settle_start = now
            if stop is None:
                assert state is not None  # fresh
                # The reference at the moment the state was received (monotonic clock of this
                # process: no clock synchronisation with the robot needed).
                q_ref_state = traj.at(state.received - t0)[0] if settle_start is None else final_q
                stop = self._following(q_ref_state, state)
            if stop is not None:
                if self._stop_step(stop, q_meas):
                    return self._finish(stop.state, progress, error, stop.message)
                k += 1
                continue

            if settle_start is None:
                q_r, _, a_r = traj.at(t)
                v_ff = (traj.at(t + period)[0] - q_r) / period
            else:
                q_r, v_ff, a_r = final_q, zeros, zeros
            v = v_ff + opts.gain * (q_ref_state - state.position)
            self._send_checked(q_r, v, a_r, state.position)
            q_last = q_r
            error = float(
                np.linalg.norm(
                    self.robot.fk_position(state.position) - self.robot.fk_position(q_ref_state)
                )
            )
            progress = min(t / duration, 1.0) if duration > 0 else 1.0
            if settle_start is not None:
                stop = self._settled(error, now - settle_start, state)
            if k % opts.status_every == 0:
                self._status("running", progress, error)
            k = self._next_tick(k, t0)

    def _watchdog_or_cancel(
        self, state: StateSample | None, now: float, q_meas: np.ndarray
    ) -> Stop | None:
        """A stop from the last command's velocity when the state is stale or cancel was asked."""
        watchdog = self.opts.watchdog
        if state is None or now - state.received > watchdog:
            age = "never" if state is None else f"{(now - state.received) * 1e3:.0f} ms ago"
            message = f"watchdog: last joint state {age} (bound {watchdog} s)"
            return self._start_stop(q_meas, self._v_prev, "fault", message)
        if self._cancel.is_set():
            return self._start_stop(q_meas, self._v_prev, "stopped", "cancelled")
        return None

    def _following(self, q_ref: np.ndarray, state: StateSample) -> Stop | None:
        """A stop when the arm is farther than the bound from the reference (see `_arm_stop`)."""
        message = following_violation(q_ref, state.position, self.bound)
        return None if message is None else self._arm_stop(state, message)

    def _settled(self, error: float, waited: float, state: StateSample) -> Stop | None:
        """After the trajectory: `done` once the tool is at the last node, a fault on timeout."""
        opts = self.opts
        if error <= opts.settle_tolerance:
            return self._start_stop(state.position, self._v_prev, "done", "")
        if waited > opts.settle_timeout:
            message = (
                f"settle timeout: tool {error * 1e3:.1f} mm from the last node after "
                f"{opts.settle_timeout:g} s (tolerance {opts.settle_tolerance * 1e3:g} mm)"
            )
            # the arm follows (the following-error bound watches that) but has not arrived:
            # ramp down from the last command, continuous in acceleration
            return self._start_stop(state.position, self._v_prev, "fault", message)
        return None

    def _arm_stop(self, state: StateSample, message: str) -> Stop:
        """A fault stop from the arm's measured velocity, not the last command's.

        The arm is not doing what it was told, so the commanded velocity is not its velocity:
        the ramp decelerates the arm's own motion (a blocked arm is at once told zero, and
        does not lurch when released). The acceleration clamp restarts from that velocity.
        """
        v = np.asarray(state.velocity, dtype=float)
        if v.shape != self._v_prev.shape or not np.all(np.isfinite(v)):
            v = self._v_prev
        v = np.clip(v, -self.limits.velocity, self.limits.velocity)
        self._v_prev = v
        return self._start_stop(state.position, v, "fault", message)

    def _stop_step(self, stop: Stop, q_meas: np.ndarray) -> bool:
        """One period of a controlled stop; True once it is over (zero sent, driver halted)."""
        result = stop.otg.update(stop.inp, stop.out)
        v = np.array(stop.out.new_velocity)
        q_r, a_r = np.array(stop.out.new_position), np.array(stop.out.new_acceleration)
        stop.out.pass_to_input(stop.inp)
        if result != ruckig.Result.Working or np.max(np.abs(v)) < 1e-9:
            zeros = np.zeros(self.robot.nq)
            self._command(q_meas, zeros, zeros)
            if stop.state != "done":
                self.driver.halt()
            return True
        self._send_checked(q_r, v, a_r, q_meas)
        return False

    def _next_tick(self, k: int, t0: float) -> int:
        """Next period index; after an overrun, resynchronise instead of sending a burst."""
        k += 1
        late = int((time.monotonic() - t0) / self.period)
        return max(k, late)

    def _send_checked(
        self, q_r: np.ndarray, v: np.ndarray, a_r: np.ndarray, q_meas: np.ndarray
    ) -> None:
        """Clamp (scaled limits) and check one command, then send it (non-finite: raise)."""
        c = clamp_velocity(v, self._v_prev, q_meas, self.limits, self.period)
        self.clamped += c.clamped
        self._v_prev = c.velocity
        self._command(q_r, c.velocity, a_r)

    def _start_stop(self, q: np.ndarray, v: np.ndarray, state: str, message: str) -> Stop:
        """Ruckig velocity interface from (q, v) to zero velocity under the scaled limits."""
        n = self.robot.nq
        lim = self.limits
        otg = ruckig.Ruckig(n, self.period)
        inp = ruckig.InputParameter(n)
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.current_position = np.asarray(q, dtype=float).tolist()
        inp.current_velocity = np.clip(v, -lim.velocity, lim.velocity).tolist()
        inp.current_acceleration = [0.0] * n
        inp.target_velocity = [0.0] * n
        inp.target_acceleration = [0.0] * n
        inp.max_velocity = lim.velocity.tolist()
        inp.max_acceleration = lim.acceleration.tolist()
        inp.max_jerk = lim.jerk.tolist()
        return Stop(otg, inp, ruckig.OutputParameter(n), state, message)

    def _finish(self, state: str, progress: float, error: float | None, message: str) -> Status:
        self.final = self._status(state, progress, error, message)
        return self.final
