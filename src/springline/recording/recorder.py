"""Record a robot's zenoh keys into an MCAP file with ROS 2 message schemas.

Zenoh callbacks only stamp the sample and put its bytes on a queue (microseconds, never a
lock the stream holds); one writer thread decodes, converts to ROS 2 CDR and writes. So a
recorder in the bridge's own process (`springline bridge --record`) never slows the stream,
and a slow disk only grows the queue.

Channels, for robot R (ROS 2 topic names, non-alphanumerics in R become `_`):
`/springline/R/joint_state` and `/springline/R/joint_command` (sensor_msgs/msg/JointState; a
command's acceleration has no field there), `/springline/R/plan`
(trajectory_msgs/msg/JointTrajectory, one per execution), and JSON text in std_msgs/msg/String
on `/springline/R/status`, `/springline/R/execution` (`{"plan": Plan, "reproduction": tool
path}`) and `/springline/R/refusals`. Log time is the arrival time; publish time the
message's own `stamp`; the MCAP sequence its `seq`.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import re
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from . import ros2

NICE = 19
"""The writer thread's nice value: the lowest priority (the bridge's threads run at -10)."""
LINGER = 0.2
"""Seconds `close()` keeps listening: samples published just before it still arrive."""
KEYS = ("joint_state", "joint_command", "status", "plans", "refusals")
"""The robot keys recorded (springline/v1/robots/<robot>/<key>)."""


@dataclass(frozen=True)
class Output:
    """One MCAP channel fed from a key: its topic suffix, ROS 2 type, and conversion."""

    topic: str
    ros_type: str
    convert: Callable[[dict[str, Any], str], dict[str, Any]]


def _text(_msg: dict[str, Any], raw: str) -> dict[str, Any]:
    return ros2.string(raw)


OUTPUTS: dict[str, tuple[Output, ...]] = {
    "joint_state": (Output("joint_state", ros2.JOINT_STATE, lambda m, _: ros2.joint_state(m)),),
    "joint_command": (Output("joint_command", ros2.JOINT_STATE, lambda m, _: ros2.joint_state(m)),),
    "status": (Output("status", ros2.STRING, _text),),
    "plans": (
        Output("plan", ros2.JOINT_TRAJECTORY, lambda m, _: ros2.joint_trajectory(m["plan"])),
        Output("execution", ros2.STRING, _text),
    ),
    "refusals": (Output("refusals", ros2.STRING, _text),),
}


def topic_prefix(robot: str) -> str:
    """`/springline/<robot>` with the robot name made a valid ROS 2 name token."""
    return "/springline/" + re.sub(r"[^A-Za-z0-9_]", "_", robot)


def default_path(directory: Path, robot: str) -> Path:
    """A new file name in `directory`: springline-<robot>-<UTC time>.mcap."""
    now = datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")
    return directory / f"springline-{re.sub(r'[^A-Za-z0-9_.-]', '_', robot)}-{now}.mcap"


class Recorder:
    """Subscribes to a robot's keys on an open zenoh session and writes one MCAP file.

    `close()` stops the subscriptions, drains the queue and finishes the file. `written`
    counts messages written per topic, `skipped` the samples that did not convert (malformed
    JSON: recorded nowhere, never fatal).
    """

    def __init__(self, session: Any, robot: str, path: Path, keys: tuple[str, ...] = KEYS):
        from mcap_ros2.writer import Writer

        from springline.bridge.keys import robot_key

        self.path = path
        self.robot = robot
        self.prefix = topic_prefix(robot)
        self.written: Counter[str] = Counter()
        self.skipped = 0
        self._received = 0
        self._count_lock = threading.Lock()
        self._queue: queue.SimpleQueue[tuple[str, int, bytes] | None] = queue.SimpleQueue()
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = path.open("wb")
        self._writer = Writer(self._file)
        self._schemas = {
            name: self._writer.register_msgdef(name, text)
            for name, text in ros2.DEFINITIONS.items()
        }
        self._thread = threading.Thread(target=self._drain, name="springline-record", daemon=True)
        self._thread.start()
        self._subs = [
            session.declare_subscriber(robot_key(robot, key), self._callback(key)) for key in keys
        ]
        self._closed = False
        self._error = ""

    def _callback(self, key: str) -> Callable[[Any], None]:
        put = self._queue.put

        def on_sample(sample: Any) -> None:
            put((key, time.time_ns(), sample.payload.to_bytes()))
            with self._count_lock:
                self._received += 1

        return on_sample

    @property
    def received(self) -> int:
        """Samples received so far (all keys)."""
        with self._count_lock:
            return self._received

    def _drain(self) -> None:
        """The writer thread: convert and write until the end marker, at a low priority, giving
        up the interpreter between messages so the stream thread never waits long for it."""
        with contextlib.suppress(AttributeError, OSError):
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), NICE)
        while (item := self._queue.get()) is not None:
            time.sleep(0)
            key, received, payload = item
            try:
                self._write(key, received, payload)
            except Exception:  # one bad sample must not end the recording
                self.skipped += 1

    def _write(self, key: str, received: int, payload: bytes) -> None:
        raw = payload.decode()
        msg = json.loads(raw)
        inner = msg.get("plan", msg) if key == "plans" else msg
        if not inner.get("stamp"):  # a Plan may carry none: stamp it when it arrived
            inner["stamp"] = received / 1e9
        stamp = float(inner["stamp"])
        published = round(stamp * 1e9)
        seq = int(inner.get("seq") or 0) & 0xFFFFFFFF
        converted = [(out, out.convert(msg, raw)) for out in OUTPUTS[key]]  # all or none
        for out, data in converted:
            topic = f"{self.prefix}/{out.topic}"
            self._writer.write_message(
                topic,
                self._schemas[out.ros_type],
                data,
                log_time=received,
                publish_time=published,
                sequence=seq,
            )
            self.written[topic] += 1

    def close(self, linger: float = LINGER) -> dict[str, Any]:
        """Stop recording after `linger` s (zenoh may still be delivering what was published
        before this call), write what is queued, finish the file; a summary of what was
        written (with `error` when the file could not be finished: a full disk, say)."""
        if not self._closed:
            self._closed = True
            time.sleep(linger)
            for sub in self._subs:
                with contextlib.suppress(Exception):  # already gone with the session
                    sub.undeclare()
            self._queue.put(None)
            self._thread.join()
            try:
                self._writer.finish()
                self._file.close()
            except OSError as exc:
                self._error = f"cannot finish {self.path}: {exc.strerror}"
        summary: dict[str, Any] = {
            "file": str(self.path),
            "messages": dict(self.written),
            "skipped": self.skipped,
        }
        if self._error:
            summary["error"] = self._error
        return summary
