"""Recordings read back by an independent reader (rosbags, with its own ROS 2 Jazzy types).

A real bridge (`--record DIR`) and a real mock robot run as processes on loopback, a separate
`springline record` process records the same robot, and one execution runs. Both files must
hold every message typed as its ROS 2 type, with the fields that type has, and nothing lost:
the commands recorded equal the count the bridge's final status reports, status and
joint_state sequence numbers have no gap.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bridge"))

from bridge_support import (
    STARTUP_TIMEOUT,
    endpoint,
    free_port,
    springline,
    start_stack_factory,
    wait_for,
)

from springline.bridge.model import RobotModel

T = "/springline/jaco2"
TYPES = {
    f"{T}/joint_state": "sensor_msgs/msg/JointState",
    f"{T}/joint_command": "sensor_msgs/msg/JointState",
    f"{T}/status": "std_msgs/msg/String",
    f"{T}/plan": "trajectory_msgs/msg/JointTrajectory",
    f"{T}/execution": "std_msgs/msg/String",
}


def read_back(path: Path) -> dict[str, list]:
    """Every message of `path` by topic, decoded by rosbags with its built-in Jazzy types
    (not the definitions in the file), after checking each channel's type name."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list] = {}
    with Reader(path) as reader:
        for conn in reader.connections:
            assert conn.msgtype == TYPES[conn.topic], conn.topic
            out.setdefault(conn.topic, [])
        for conn, _t, raw in reader.messages():
            out[conn.topic].append(store.deserialize_cdr(raw, conn.msgtype))
    return out


def sequences(path: Path, topic: str) -> list[int]:
    """The MCAP sequence numbers of `topic`'s messages in log-time order (the mcap reader)."""
    from mcap.reader import make_reader

    with path.open("rb") as f:
        return [m.sequence for _s, _c, m in make_reader(f).iter_messages(topics=[topic])]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory):
    """One execution recorded twice: by the bridge (--record) and by `springline record`."""
    tmp = tmp_path_factory.mktemp("rec")
    start, cleanup = start_stack_factory(tmp)
    try:
        stack = start(bridge_args=("--record", str(tmp / "bridge")))
        out = tmp / "record.mcap"
        log = (tmp / "record.log").open("w")
        rec = subprocess.Popen(
            springline(
                "record",
                "--out",
                str(out),
                "--listen",
                endpoint(free_port()),
                "--connect",
                endpoint(stack.bridge_port),
            ),
            stdout=subprocess.PIPE,
            stderr=log,
            text=True,
        )
        wait_for(lambda: "recording" in (tmp / "record.log").read_text(), STARTUP_TIMEOUT, "record")
        q = np.array(stack.recorder.get("joint_state")[-1]["position"])
        p = RobotModel("jaco2").fk_position(q)
        s = np.concatenate([np.linspace(0, 1, 15), np.linspace(1, 0, 15)[1:]])
        path = (p + np.outer(s, [0.0, -0.04, -0.08])).tolist()
        plan, err = stack.query("execute", {"reproduction": path, "orientation": "free"})
        assert err is None, err
        final = stack.wait_done(plan["execution"])
        time.sleep(1.0)  # what reached this session reaches the recorder's too, give it time
        rec.send_signal(signal.SIGINT)
        summary = json.loads(rec.communicate(timeout=60)[0].strip().splitlines()[-1])
        stack.processes["bridge"].send_signal(signal.SIGTERM)
        stack.processes["bridge"].wait(timeout=60)
        files = list((tmp / "bridge").glob("*.mcap"))
        assert len(files) == 1, files
        yield {"bridge": files[0], "record": out}, plan, final, path, summary
    finally:
        cleanup()


@pytest.mark.parametrize("who", ["bridge", "record"])
def test_every_message_is_its_ros2_type_and_none_is_lost(recorded, who: str) -> None:
    files, plan, final, path, _ = recorded
    msgs = read_back(files[who])
    assert set(msgs) == set(TYPES), set(msgs) ^ set(TYPES)
    names = RobotModel("jaco2").joint_names

    # commands: exactly the count the bridge reports for the execution
    commands = msgs[f"{T}/joint_command"]
    assert final["state"] == "done"
    assert len(commands) == final["commands"] > 0
    assert all(list(c.name) == names and len(c.position) == 7 for c in commands)

    # status: the bridge numbers them 1, 2, ...; none missing, the final one present
    statuses = [json.loads(m.data) for m in msgs[f"{T}/status"]]
    seqs = [s["seq"] for s in statuses]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert final in statuses
    if who == "bridge":  # recording started before the bridge: its first status too
        assert seqs[0] == 1 and statuses[0]["message"] == "bridge ready"

    # joint states: in order, each once (the MCAP sequence is the robot's seq); the robot's
    # publisher drops states under congestion by design (zenoh's default), so a gap in what
    # reached this process is the transport's, not the recording's (see the test below)
    states = msgs[f"{T}/joint_state"]
    seq = sequences(files[who], f"{T}/joint_state")
    assert len(seq) == len(states) and np.all(np.diff(seq) > 0)
    stamps = [s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states]
    assert np.all(np.diff(stamps) > 0)
    assert all(list(s.name) == names and len(s.velocity) == 7 for s in states)
    assert len(states) > len(commands) / 2  # the robot publishes at 100 Hz, like the stream

    # the plan: one JointTrajectory with the plan's nodes at their times
    (traj,) = msgs[f"{T}/plan"]
    assert list(traj.joint_names) == names
    assert len(traj.points) == len(plan["joint_path"])
    np.testing.assert_allclose([p.positions for p in traj.points], plan["joint_path"])
    t = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in traj.points]
    np.testing.assert_allclose(t, plan["times"], atol=1e-9)
    (execution,) = [json.loads(m.data) for m in msgs[f"{T}/execution"]]
    assert execution["plan"]["execution"] == plan["execution"]
    np.testing.assert_allclose(execution["reproduction"], path)


def test_record_reports_what_it_wrote(recorded) -> None:
    files, *_, summary = recorded
    msgs = read_back(files["record"])
    assert summary["file"] == str(files["record"])
    assert summary["skipped"] == 0
    assert summary["messages"] == {topic: len(m) for topic, m in msgs.items()}


def test_a_burst_is_recorded_whole_and_in_order(tmp_path: Path) -> None:
    """Every sample a recorder receives is written: 3,000 joint states and 300 statuses put
    as fast as one session can, delivered in-process (no transport that could drop; zenoh
    may call the callbacks a little after the puts return, hence the wait)."""
    from springline.bridge.zenoh_config import open_session
    from springline.recording.recorder import Recorder

    session = open_session([endpoint(free_port())], [])
    try:
        recorder = Recorder(session, "arm-1", tmp_path / "burst.mcap")
        names = RobotModel("jaco2").joint_names
        for i in range(1, 3001):
            state = {"stamp": 1.8e9 + i * 0.01, "seq": i, "name": names, "position": [i] * 7}
            session.put("springline/v1/robots/arm-1/joint_state", json.dumps(state))
            if i % 10 == 0:
                status = {"seq": i // 10, "state": "running", "progress": i / 3000}
                session.put("springline/v1/robots/arm-1/status", json.dumps(status))
        session.put("springline/v1/robots/arm-1/status", "{not json")
        wait_for(lambda: recorder.received == 3301, 30, "every sample to arrive")
        summary = recorder.close()
    finally:
        session.close()
    assert summary["skipped"] == 1
    path = tmp_path / "burst.mcap"
    assert sequences(path, "/springline/arm_1/joint_state") == list(range(1, 3001))
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(path) as reader:
        got = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        positions = [
            store.deserialize_cdr(raw, c.msgtype).position[0]
            for c, _t, raw in reader.messages()
            if c.topic.endswith("joint_state")
        ]
    assert got == {
        "/springline/arm_1/joint_state": ("sensor_msgs/msg/JointState", 3000),
        "/springline/arm_1/status": ("std_msgs/msg/String", 300),
    }
    assert positions == list(range(1, 3001))
