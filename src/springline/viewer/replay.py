"""`springline view --replay FILE`: a recording played back (the arm moving, the planned and
executed tool paths, the execution's status) with a time slider and a play button."""

from __future__ import annotations

import threading
import time

import numpy as np
import viser

from springline.recording.replay import PlannedRun, Replay

from .motion import ArmView

FRAME = 1 / 30
"""Seconds between two frames while playing."""
PATH_STEP = 1e-3
"""The executed path keeps a state once the tool moved this far (m) from the last kept."""


def _thinned(points: np.ndarray, step: float) -> list[int]:
    """Indices of `points` (m, 3), each at least `step` from the previous kept one."""
    kept: list[int] = []
    for i, p in enumerate(points):
        if not kept or np.linalg.norm(p - points[kept[-1]]) >= step:
            kept.append(i)
    return kept


def status_text(status: dict | None) -> str:
    """One line about a Springline status: execution, state, progress, tracking error."""
    if status is None:
        return "_no status yet_"
    err = status.get("tracking_error")
    err_text = "–" if err is None else f"{err * 1e3:.2f} mm"
    return (
        f"`{status.get('execution') or '-'}` **{status.get('state', '?')}** "
        f"{float(status.get('progress', 0.0)):.0%}, tracking error {err_text}"
    )


class ReplayView:
    """A recording on a viser server: `seek(t)` shows the moment `t` s after its start."""

    def __init__(self, server: viser.ViserServer, replay: Replay, robot: str | None = None):
        if not len(replay.t):
            raise ValueError("the recording has no joint states to replay")
        self.server = server
        self.replay = replay
        self.arm = ArmView(server, robot or replay.robot)
        self.tool = self.arm.tool_path(replay.q)
        self.kept = np.array(_thinned(self.tool, PATH_STEP), dtype=int)
        self.arm.look_at_arm(self.tool)
        self._plan: PlannedRun | None = None
        self._playing = threading.Event()
        gui = server.gui
        gui.add_markdown(
            f"**Springline replay** `{replay.robot}`  \n"
            f"{len(replay.t)} joint states over {replay.duration:.2f} s, "
            f"{len(replay.plans)} executions"
        )
        self.status = gui.add_markdown("")
        self.slider = gui.add_slider("time (s)", 0.0, max(replay.duration, 0.01), 0.01, 0.0)
        self.play_button = gui.add_button("Play")
        self.speed = gui.add_dropdown("speed", ("0.25", "0.5", "1", "2", "4"), initial_value="1")

        @self.slider.on_update
        def _(_event: object) -> None:
            self.seek(self.slider.value)

        @self.play_button.on_click
        def _(_event: object) -> None:
            if self._playing.is_set():
                self._playing.clear()
            else:
                self.play()

        self.seek(0.0)

    def seek(self, t: float) -> None:
        """Show the arm, the plan in force and the tool path executed since it, at time `t`."""
        i = self.replay.index_at(t)
        self.arm.set_q(self.replay.q[i])
        plan = self.replay.plan_at(t)
        if plan is not self._plan:
            self._plan = plan
            if plan is not None:
                self.arm.set_plan(plan.joint_path, plan.reproduction)
        since = 0 if plan is None else int(np.searchsorted(self.replay.t, plan.t))
        lo, hi = np.searchsorted(self.kept, [since, i], side="left")
        shown = [since, *self.kept[lo:hi].tolist(), i] if i >= since else []
        self.arm.set_executed(self.tool[sorted(set(shown))])
        self.status.content = status_text(self.replay.status_at(t))

    def play(self) -> None:
        """Play from the slider's time (from the start when at the end) on a thread."""
        if self.slider.value >= self.replay.duration:
            self.slider.value = 0.0
        self._playing.set()
        self.play_button.label = "Pause"
        threading.Thread(target=self._run, name="springline-replay", daemon=True).start()

    def _run(self) -> None:
        last = time.monotonic()
        while self._playing.is_set():
            time.sleep(FRAME)
            now = time.monotonic()
            t = min(
                self.slider.value + (now - last) * float(self.speed.value), self.replay.duration
            )
            last = now
            self.slider.value = t  # its on_update seeks
            if t >= self.replay.duration:
                break
        self._playing.clear()
        self.play_button.label = "Play"
