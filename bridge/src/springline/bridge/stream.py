"""The streaming loop: one execution, at a fixed rate on the monotonic clock.

Every period it reads the latest joint state, checks the watchdog, the emergency stop and
cancel, samples the trajectory, adds position feedback against the reference at the time the
state arrived, clamps and checks the command, stamps and numbers it, and sends it. After the
trajectory it holds the last node until the tool has settled. A controlled stop (cancel, lost
feedback) ramps the velocity to zero with Ruckig's velocity interface under the robot's
acceleration and jerk limits; an emergency stop sends zero at once and halts the driver.
Progress, tracking error and the measured period jitter go out as `Status`.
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

from .drivers.base import Driver
from .model import RobotModel
from .planner import PlannedExecution
from .safety import clamp_velocity


@dataclass(frozen=True)
class StreamOptions:
    """Timing and feedback of the loop.

    `watchdog` (s): a state older than this stops the motion and faults. `gain` (1/s): position
    feedback on top of the trajectory's velocity. The end of motion waits until the tool is
    within `settle_tolerance` (m) of the last node, at most `settle_timeout` (s). Statuses go
    out every `status_every` periods. The last `spin` seconds before a tick are busy-waited.
    With `realtime`, the streaming thread asks for real-time scheduling (`raise_priority`) and
    the interpreter's thread switch interval is shortened so that zenoh callback threads
    cannot hold the GIL for the default 5 ms.
    """

    watchdog: float = 0.1
    gain: float = 4.0
    settle_tolerance: float = 1e-4
    settle_timeout: float = 2.0
    status_every: int = 10
    spin: float = 0.0005
    realtime: bool = True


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
        n = self.robot.nq
        period, opts = self.period, self.opts
        duration = traj.duration
        final_q = traj.waypoints[-1]
        zeros = np.zeros(n)
        v_prev = zeros.copy()
        q_last = traj.waypoints[0].copy()
        t0 = time.monotonic()
        phase = "track"
        settle_start = 0.0
        stop_otg: tuple[ruckig.Ruckig, ruckig.InputParameter, ruckig.OutputParameter] | None = None
        stop_state, stop_message = "stopped", ""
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
                self.driver.halt()
                gone = "robot is gone (liveliness lost)"
                if phase == "stopping" and stop_state == "fault":  # keep the first cause
                    gone = f"{stop_message}; then {gone}"
                return self._finish("fault", progress, error, gone)

            fresh = state is not None and now - state.received <= opts.watchdog
            if phase != "stopping" and (not fresh or self._cancel.is_set()):
                if not fresh:
                    age = "never" if state is None else f"{(now - state.received) * 1e3:.0f} ms ago"
                    stop_state = "fault"
                    stop_message = f"watchdog: last joint state {age} (bound {opts.watchdog} s)"
                else:
                    stop_state, stop_message = "stopped", "cancelled"
                stop_otg = self._start_stop(q_meas, v_prev)
                phase = "stopping"

            if phase == "stopping":
                assert stop_otg is not None
                otg, inp, out = stop_otg
                result = otg.update(inp, out)
                v = np.array(out.new_velocity)
                q_r, a_r = np.array(out.new_position), np.array(out.new_acceleration)
                out.pass_to_input(inp)
                if result != ruckig.Result.Working or np.max(np.abs(v)) < 1e-9:
                    self._command(q_meas, zeros, zeros)
                    self.driver.halt()
                    return self._finish(stop_state, progress, error, stop_message)
                self._send_checked(q_r, v, a_r, q_meas, v_prev)
                v_prev = self._last_v
                k += 1
                continue

            if phase == "track" and t >= duration:
                phase, settle_start = "settle", now
            if phase == "track":
                q_r, _, a_r = traj.at(t)
                v_ff = (traj.at(t + period)[0] - q_r) / period
            else:
                q_r, v_ff, a_r = final_q, zeros, zeros
            assert state is not None  # fresh
            # The reference at the moment the state was received (monotonic clock of this
            # process: no clock synchronisation with the robot needed).
            q_ref_state = traj.at(state.received - t0)[0] if phase == "track" else final_q
            v = v_ff + opts.gain * (q_ref_state - state.position)
            self._send_checked(q_r, v, a_r, state.position, v_prev)
            v_prev = self._last_v
            q_last = q_r
            error = float(
                np.linalg.norm(
                    self.robot.fk_position(state.position) - self.robot.fk_position(q_ref_state)
                )
            )
            progress = min(t / duration, 1.0) if duration > 0 else 1.0
            if phase == "settle":
                settled = error <= opts.settle_tolerance
                if settled or now - settle_start > opts.settle_timeout:
                    self._command(state.position, zeros, zeros)
                    msg = "" if settled else f"settle timeout at {error * 1e3:.3f} mm"
                    return self._finish("done", 1.0, error, msg)
            if k % opts.status_every == 0:
                self._status("running", progress, error)
            k = self._next_tick(k, t0)

    def _next_tick(self, k: int, t0: float) -> int:
        """Next period index; after an overrun, resynchronise instead of sending a burst."""
        k += 1
        late = int((time.monotonic() - t0) / self.period)
        return max(k, late)

    def _send_checked(
        self,
        q_r: np.ndarray,
        v: np.ndarray,
        a_r: np.ndarray,
        q_meas: np.ndarray,
        v_prev: np.ndarray,
    ) -> None:
        """Clamp and check one command, then send it (non-finite: raise, the loop halts)."""
        c = clamp_velocity(v, v_prev, q_meas, self.robot.limits, self.period)
        self.clamped += c.clamped
        self._last_v = c.velocity
        self._command(q_r, c.velocity, a_r)

    def _start_stop(
        self, q: np.ndarray, v: np.ndarray
    ) -> tuple[ruckig.Ruckig, ruckig.InputParameter, ruckig.OutputParameter]:
        """Ruckig velocity interface from (q, v) to zero velocity under the full limits."""
        n = self.robot.nq
        lim = self.robot.limits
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
        return otg, inp, ruckig.OutputParameter(n)

    def _finish(self, state: str, progress: float, error: float | None, message: str) -> Status:
        self.final = self._status(state, progress, error, message)
        return self.final
