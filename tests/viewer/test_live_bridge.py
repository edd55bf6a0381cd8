"""The live view during a real execution: a bridge and a mock robot as processes on loopback,
the view on the test's zenoh session; the plan comes from the bridge's `plans` key, the arm
and the executed path from the robot's joint_state, the state from the bridge's status."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import viser

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bridge"))

from bridge_support import start_stack_factory, wait_for

from springline.bridge.model import RobotModel
from springline.viewer.live import LiveView

MODEL = RobotModel("jaco2")


def test_the_arm_follows_an_execution_with_its_planned_and_executed_paths(tmp_path: Path) -> None:
    start, cleanup = start_stack_factory(tmp_path)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    live = None
    try:
        stack = start()
        live = LiveView(server, stack.session, "jaco2", "jaco2")
        q = np.array(stack.recorder.get("joint_state")[-1]["position"])
        p = MODEL.fk_position(q)
        path = (p + np.outer(np.linspace(0, 1, 20), [0.0, 0.06, -0.06])).tolist()
        plan, err = stack.query("execute", {"reproduction": path, "orientation": "free"})
        assert err is None, err
        final = stack.wait_done(plan["execution"])
        assert final["state"] == "done"
        wait_for(lambda: "done" in live.status.content, 30, "the final status in the panel")
        seg = np.asarray(live.arm.planned.points)
        planned = np.vstack([seg[:, 0], seg[-1:, 1]])
        expected = [MODEL.fk_position(np.array(qj)) for qj in plan["joint_path"]]
        np.testing.assert_allclose(planned, expected, atol=1e-5)
        np.testing.assert_allclose(live.arm.targets.points, path, atol=1e-5)
        last = MODEL.fk_position(np.array(stack.recorder.get("joint_state")[-1]["position"]))

        def executed_to_the_end() -> bool:
            tip = np.asarray(live.arm.executed.points)[-1, 1]
            return bool(np.allclose(tip, last, atol=1e-4))

        wait_for(executed_to_the_end, 30, "the executed path to reach the arm's last position")
        np.testing.assert_allclose(live.arm.tool.position, last, atol=1e-4)
        seg = np.asarray(live.arm.executed.points)
        executed = np.vstack([seg[:, 0], seg[-1:, 1]])
        # the arm went where the plan said: every executed point near the planned path
        gaps = [np.min(np.linalg.norm(planned - e, axis=1)) for e in executed]
        assert max(gaps) < 0.01
        assert np.linalg.norm(executed[-1] - path[-1]) < 0.002
    finally:
        if live is not None:
            live.close()
        server.stop()
        cleanup()
