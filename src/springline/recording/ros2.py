"""ROS 2 message definitions and the conversions from Springline's wire JSON to them.

The definitions are the ROS 2 ones (`ros2msg` text with their dependencies, as `ros2 bag`
writes them into MCAP schemas), so ROS 2 tools, Foxglove and rosbags decode the recordings
without Springline. Springline's own JSON (status, the execution's plan and tool path) goes
in `std_msgs/msg/String` so every channel stays a ROS 2 type that those tools read.
"""

from __future__ import annotations

import math
from typing import Any

SEPARATOR = "=" * 80
TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"


def _with(main: str, *deps: tuple[str, str]) -> str:
    """`main` followed by each dependency as `MSG: <type>` after a separator line."""
    return main + "".join(f"{SEPARATOR}\nMSG: {name}\n{text}" for name, text in deps)


JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
STRING = "std_msgs/msg/String"

DEFINITIONS: dict[str, str] = {
    JOINT_STATE: _with(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n",
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
    ),
    JOINT_TRAJECTORY: _with(
        "std_msgs/Header header\nstring[] joint_names\nJointTrajectoryPoint[] points\n",
        (
            "trajectory_msgs/JointTrajectoryPoint",
            "float64[] positions\nfloat64[] velocities\nfloat64[] accelerations\n"
            "float64[] effort\nbuiltin_interfaces/Duration time_from_start\n",
        ),
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
        ("builtin_interfaces/Duration", TIME),
    ),
    STRING: "string data\n",
}
"""ROS 2 type name -> its message definition (with dependencies), as MCAP schema data."""


def stamp(seconds: float) -> dict[str, int]:
    """A builtin_interfaces Time (or Duration) from seconds."""
    sec = math.floor(seconds)
    nanosec = min(round((seconds - sec) * 1e9), 999_999_999)
    return {"sec": int(sec), "nanosec": int(nanosec)}


def header(seconds: float, frame_id: str = "") -> dict[str, Any]:
    """A std_msgs Header stamped at `seconds` since the epoch."""
    return {"stamp": stamp(seconds), "frame_id": frame_id}


def joint_state(msg: dict[str, Any]) -> dict[str, Any]:
    """sensor_msgs/JointState from a Springline joint_state (or joint_command: its position and
    velocity; the acceleration has no field there and stays in the command)."""
    return {
        "header": header(float(msg.get("stamp", 0.0))),
        "name": list(msg["name"]),
        "position": [float(v) for v in msg["position"]],
        "velocity": [float(v) for v in msg.get("velocity", [])],
        "effort": [float(v) for v in msg.get("effort", [])],
    }


def joint_trajectory(plan: dict[str, Any]) -> dict[str, Any]:
    """trajectory_msgs/JointTrajectory of a Plan: its sampled trajectory when it has one
    (positions, velocities, accelerations), else its nodes at their times."""
    samples = plan.get("samples")
    points = []
    if samples:
        for i, t in enumerate(samples["t"]):
            points.append(
                {
                    "positions": samples["positions"][i],
                    "velocities": samples["velocities"][i],
                    "accelerations": samples["accelerations"][i],
                    "effort": [],
                    "time_from_start": stamp(t),
                }
            )
    else:
        times = plan.get("times") or [0.0] * len(plan["joint_path"])
        for q, t in zip(plan["joint_path"], times, strict=True):
            points.append(
                {
                    "positions": q,
                    "velocities": [],
                    "accelerations": [],
                    "effort": [],
                    "time_from_start": stamp(t),
                }
            )
    return {
        "header": header(float(plan.get("stamp") or 0.0)),
        "joint_names": list(plan["joint_names"]),
        "points": points,
    }


def string(text: str) -> dict[str, str]:
    """std_msgs/String carrying `text` (Springline JSON)."""
    return {"data": text}
