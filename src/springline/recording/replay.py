"""Read a Springline MCAP recording back for replay: joint states, plans and statuses.

Uses the MCAP project's own ROS 2 decoder (the definitions stored in the file), so any file
with these ROS 2 types on `/springline/<robot>/...` topics replays, whoever wrote it.
"""

from __future__ import annotations

import bisect
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class PlannedRun:
    """One execution's plan: when it was stamped (s from the recording's start), its
    joint path (n, nq) and its times (s), and the requested tool path (n, 3; may be empty)."""

    execution: str
    t: float
    joint_path: np.ndarray
    times: np.ndarray
    reproduction: np.ndarray


@dataclass
class Replay:
    """A recording in memory: joint states at times `t` (s from `start`; publish time, the
    messages' own stamps, so a replay keeps the robot's timing), the plans
    and statuses in order; `robot` is the topic's robot name."""

    robot: str
    start: float
    joint_names: list[str] = field(default_factory=list)
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    plans: list[PlannedRun] = field(default_factory=list)
    statuses: list[tuple[float, dict[str, Any]]] = field(default_factory=list)

    end: float = 0.0

    @property
    def duration(self) -> float:
        """Seconds from the first message to the last (any topic)."""
        return self.end

    def index_at(self, t: float) -> int:
        """The last joint state at or before `t` (0 before the first)."""
        return max(int(np.searchsorted(self.t, t, side="right")) - 1, 0)

    def plan_at(self, t: float) -> PlannedRun | None:
        """The plan stamped last at or before `t`."""
        i = bisect.bisect_right([p.t for p in self.plans], t)
        return self.plans[i - 1] if i else None

    def status_at(self, t: float) -> dict[str, Any] | None:
        """The status stamped last at or before `t` (statuses are kept in time order)."""
        i = bisect.bisect_right(self.statuses, t, key=lambda item: item[0])
        return self.statuses[i - 1][1] if i else None


def _seconds(stamp: Any) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def read(path: Path) -> Replay:
    """Read `path` (an MCAP file written by `springline record` or `bridge --record`)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with Path(path).open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        messages = [
            (channel.topic, message.publish_time, ros)
            for _schema, channel, message, ros in reader.iter_decoded_messages(log_time_order=True)
        ]
    if not messages:
        raise ValueError(f"{path}: no ROS 2 messages")
    start = min(published for _, published, _ in messages) * 1e-9
    robots = {topic.split("/")[2] for topic, _, _ in messages if topic.count("/") >= 3}
    end = max(published for _, published, _ in messages) * 1e-9 - start
    replay = Replay(robot=sorted(robots)[0] if robots else "", start=start, end=end)
    times, rows = [], []
    for full_topic, published, msg in messages:
        topic = full_topic.rsplit("/", 1)[-1]
        t = published * 1e-9 - start
        if topic == "joint_state":
            replay.joint_names = list(msg.name)
            times.append(t)
            rows.append(list(msg.position))
        elif topic == "execution":
            body = json.loads(msg.data)
            plan = body["plan"]
            replay.plans.append(
                PlannedRun(
                    plan["execution"],
                    t,
                    np.array(plan["joint_path"], dtype=float),
                    np.array(plan.get("times") or [], dtype=float),
                    np.array(body.get("reproduction") or [], dtype=float).reshape(-1, 3),
                )
            )
        elif topic == "status":
            replay.statuses.append((t, json.loads(msg.data)))
    replay.plans.sort(key=lambda p: p.t)
    replay.statuses.sort(key=lambda item: item[0])
    if rows:
        order = np.argsort(times, kind="stable")
        replay.t = np.asarray(times)[order]
        replay.q = np.asarray(rows, dtype=float)[order]
    return replay
