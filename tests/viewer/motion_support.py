"""A recording the replay tests play: a real offline plan (the bridge's planner) announced on
`plans`, then its trajectory as 100 Hz joint states and statuses, all put on a zenoh session
and written by the Recorder (what `bridge --record` does, without the processes)."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from support.net import free_port as free_port

from springline.bridge.model import RobotModel
from springline.bridge.planner import plan_execution
from springline.schemas.robot import ExecuteRequest


@dataclass(frozen=True)
class Recorded:
    """The file and what went into it: the plan, the path, the states' times and angles."""

    path: Path
    plan: dict
    reproduction: np.ndarray
    t: np.ndarray
    q: np.ndarray


def tool_arc(model: RobotModel, n: int = 25) -> np.ndarray:
    """A tool path from the rest pose: a quarter circle down and sideways (n nodes)."""
    p0 = model.fk_position(model.rest)
    a = np.linspace(0, np.pi / 2, n)
    return p0 + np.c_[0.1 * np.sin(a), 0.1 * (1 - np.cos(a)), -0.05 * np.sin(a)]


def make_recording(path: Path, robot: str = "jaco2") -> Recorded:
    """Plan an arc, record its announcement, 100 Hz states along it and its statuses."""
    from springline.bridge.zenoh_config import open_session
    from springline.recording.recorder import Recorder

    model = RobotModel(robot)
    points = tool_arc(model)
    request = ExecuteRequest(reproduction=points.tolist(), orientation="free", sample_hz=100.0)
    planned = plan_execution(model, request, points, model.rest, "e-replay-1")
    t0 = 1.8e9
    plan = json.loads(planned.plan.model_copy(update={"stamp": t0}).model_dump_json())
    samples = plan["samples"]
    session = open_session([f"tcp/127.0.0.1:{free_port()}"], [])
    key = f"springline/v1/robots/{robot}"
    try:
        recorder = Recorder(session, robot, path)
        puts = 1
        session.put(f"{key}/plans", json.dumps({"plan": plan, "reproduction": points.tolist()}))
        for i, (t, q) in enumerate(zip(samples["t"], samples["positions"], strict=True)):
            state = {"stamp": t0 + t, "seq": i + 1, "name": model.joint_names, "position": q}
            session.put(f"{key}/joint_state", json.dumps(state))
            puts += 1
            if i % 10 == 0:
                status = {
                    "stamp": t0 + t,
                    "seq": i // 10 + 1,
                    "execution": "e-replay-1",
                    "state": "running",
                    "progress": t / plan["duration"],
                    "tracking_error": 0.0004,
                }
                session.put(f"{key}/status", json.dumps(status))
                puts += 1
        end = {"stamp": t0 + samples["t"][-1] + 0.01, "seq": 99, "execution": "e-replay-1"}
        session.put(f"{key}/status", json.dumps({**end, "state": "done", "progress": 1.0}))
        puts += 1
        deadline = time.monotonic() + 30
        while recorder.received < puts and time.monotonic() < deadline:
            time.sleep(0.01)  # zenoh may deliver in-session samples a little later
        recorder.close()
    finally:
        session.close()
    return Recorded(
        path, plan, points, np.array(samples["t"]), np.array(samples["positions"], dtype=float)
    )
