"""The arm in motion, read through viser's own handles: a recording replayed (the arm where
the recording had it, the planned and executed tool paths, the status) and a live robot
key followed over a real zenoh link."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator

import numpy as np
import pytest
import viser

from springline.bridge.model import RobotModel
from springline.recording.replay import read
from springline.viewer.live import LiveView
from springline.viewer.replay import ReplayView

from .motion_support import Recorded, free_port, make_recording

MODEL = RobotModel("jaco2")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Recorded:
    return make_recording(tmp_path_factory.mktemp("rec") / "arc.mcap")


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


def wait_for(predicate, timeout: float = 30.0):
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)
    return value


def path_points(handle: viser.LineSegmentsHandle) -> np.ndarray:
    """The polyline a segments handle draws (n, 3)."""
    seg = np.asarray(handle.points)
    return np.vstack([seg[:, 0], seg[-1:, 1]])


def test_the_recording_reads_back_as_it_was_made(recorded: Recorded) -> None:
    replay = read(recorded.path)
    assert replay.robot == "jaco2" and replay.joint_names == MODEL.joint_names
    np.testing.assert_allclose(replay.q, recorded.q)
    np.testing.assert_allclose(replay.t, recorded.t - recorded.t[0], atol=1e-6)
    (plan,) = replay.plans
    np.testing.assert_allclose(plan.joint_path, recorded.plan["joint_path"])
    np.testing.assert_allclose(plan.reproduction, recorded.reproduction)
    assert replay.statuses[-1][1]["state"] == "done"


def test_replay_shows_the_arm_and_both_tool_paths_at_any_time(
    server: viser.ViserServer, recorded: Recorded
) -> None:
    view = ReplayView(server, read(recorded.path))
    arm = view.arm
    planned = path_points(arm.planned)
    expected = [MODEL.fk_position(q) for q in recorded.plan["joint_path"]]
    np.testing.assert_allclose(planned, expected, atol=1e-6)
    np.testing.assert_allclose(arm.targets.points, recorded.reproduction, atol=1e-6)
    for frac in (0.3, 0.7):
        t = frac * float(recorded.t[-1] - recorded.t[0])
        view.slider.value = t  # what dragging the slider does
        i = int(np.searchsorted(recorded.t - recorded.t[0], t, side="right")) - 1
        tool = MODEL.fk_position(recorded.q[i])
        np.testing.assert_allclose(arm.tool.position, tool, atol=1e-6)
        executed = path_points(arm.executed)
        moved = np.sum(np.linalg.norm(np.diff(executed, axis=0), axis=1))
        assert len(executed) <= min(i + 1, moved * 1e3 + 2)  # at most a point per mm
        np.testing.assert_allclose(executed[-1], tool, atol=1e-6)
        np.testing.assert_allclose(executed[0], MODEL.fk_position(recorded.q[0]), atol=1e-6)
        assert "running" in view.status.content and "0.40 mm" in view.status.content
    # the executed path follows the planned one: every executed point lies near it
    near = [np.min(np.linalg.norm(planned - p, axis=1)) for p in path_points(arm.executed)]
    spacing = np.max(np.linalg.norm(np.diff(planned, axis=0), axis=1))
    assert max(near) < spacing


def test_play_runs_to_the_end(server: viser.ViserServer, recorded: Recorded) -> None:
    view = ReplayView(server, read(recorded.path))
    view.speed.value = "4"
    view.play()  # what "Play" runs (the browser test clicks it)
    wait_for(lambda: view.slider.value >= view.replay.duration and view.play_button.label == "Play")
    np.testing.assert_allclose(view.arm.tool.position, MODEL.fk_position(recorded.q[-1]), atol=1e-6)
    assert "done" in view.status.content
    full = np.array([MODEL.fk_position(q) for q in recorded.q])
    executed = path_points(view.arm.executed)
    near = [np.min(np.linalg.norm(executed - p, axis=1)) for p in full]
    assert max(near) < 1e-3 + 1e-9  # every state's tool position within a millimetre


def test_live_view_follows_joint_state_plans_and_status(server: viser.ViserServer) -> None:
    from springline.bridge.zenoh_config import open_session

    port = free_port()
    viewer_session = open_session([f"tcp/127.0.0.1:{port}"], [])
    robot_session = open_session([f"tcp/127.0.0.1:{free_port()}"], [f"tcp/127.0.0.1:{port}"])
    key = "springline/v1/robots/arm-7"
    live = LiveView(server, viewer_session, "arm-7", "jaco2")
    try:
        for name in ("joint_state", "plans", "status"):  # the viewer's subscriptions arrived
            wait_for(lambda name=name: _matched(robot_session, f"{key}/{name}"))
        qs = MODEL.rest + np.outer(np.linspace(0, 0.4, 60), [1, 0.5, 0, -0.5, 0, 0.3, 0])
        plan = {"execution": "e-9", "joint_names": MODEL.joint_names, "joint_path": qs.tolist()}
        robot_session.put(f"{key}/plans", json.dumps({"plan": plan, "reproduction": None}))
        wait_for(lambda: live.arm.planned.visible)
        expected = np.array([MODEL.fk_position(q) for q in qs])
        np.testing.assert_allclose(path_points(live.arm.planned), expected, atol=1e-6)
        for i, q in enumerate(qs):
            state = {"stamp": time.time(), "seq": i + 1, "name": MODEL.joint_names}
            robot_session.put(f"{key}/joint_state", json.dumps({**state, "position": q.tolist()}))
            time.sleep(0.01)
        status = {"execution": "e-9", "state": "done", "progress": 1.0, "tracking_error": 0.002}
        robot_session.put(f"{key}/status", json.dumps(status))
        last = MODEL.fk_position(qs[-1])
        wait_for(lambda: np.allclose(live.arm.tool.position, last, atol=1e-6))
        wait_for(lambda: "done" in live.status.content)
        assert "2.00 mm" in live.status.content
        wait_for(lambda: np.allclose(path_points(live.arm.executed)[-1], last, atol=1e-6))
        executed = path_points(live.arm.executed)
        assert len(executed) > 10  # one point per mm the tool moved
        steps = np.linalg.norm(np.diff(executed, axis=0), axis=1)
        assert np.all(steps[:-1] >= 1e-3 - 1e-9)  # then the tool's own position
        assert live.drawn > 0 and len(live.lags) == live.drawn
    finally:
        live.close()
        robot_session.close()
        viewer_session.close()


def _matched(session, key: str) -> bool:
    pub = session.declare_publisher(key)
    try:
        status = pub.matching_status
        return bool(getattr(status, "matching", status))
    finally:
        pub.undeclare()
