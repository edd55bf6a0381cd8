"""Execute the paper's Jaco2 box-opening task on the mock robot, end to end on loopback.

Starts `springline mock-robot` and `springline bridge --driver mock` as their own processes
(zenoh peers, multicast scouting off, explicit 127.0.0.1 endpoints), asks the bridge to execute
the tool path, follows its status, and prints where the tool ended.

The tool path is the reproduction of the real box-opening demonstration
(`springline.engine.examples.jaco_box_problem`, the paper's parameters: 50 nodes,
stretch = bend = 1, un-normalised, x and y of every node in an L1 ball of radius
(1 - sigma) * 0.05), or the demonstration's 50 nodes themselves if the engine refuses.

Usage: `uv run python examples/04_execute_on_mock_robot.py [--limit N] [--sigma 0.5]`.
Reads jaco_box_pushing.h5 from the repository's data/, or from $SPRINGLINE_DATA when set
(the bridge and the mock robot it starts inherit the environment).
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import threading
import time

import numpy as np

from springline.engine.examples import DataMissing, jaco_box_problem, recording


def free_port() -> int:
    """A free TCP port on 127.0.0.1."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_configuration() -> np.ndarray:
    """The recorded start configuration (7,) of the box-opening demonstration."""
    import h5py

    with h5py.File(recording("jaco_box_pushing.h5"), "r") as f:
        return np.array(f["joint_state_info/joint_positions"][0])


def tool_path(sigma: float) -> tuple[np.ndarray, str]:
    """The path to execute: the engine's reproduction, or the demo nodes if it refuses."""
    problem = jaco_box_problem(confidence=sigma).model_copy(update={"confidence": False})
    nodes = np.array(problem.demonstrations[0].points)
    try:
        from springline.engine import solve

        result = solve(problem)
        return np.array(result.reproduction), f"engine reproduction (sigma = {sigma})"
    except Exception as exc:  # the engine refusing: say why
        reason = type(exc).__name__ + (f": {exc}" if str(exc) else "")
        return nodes, f"demonstration nodes (the engine refused: {reason})"


def main(limit: int | None, sigma: float, speed_scale: float) -> int:
    """Run the whole thing; returns the process exit code."""
    try:
        q0 = start_configuration()
    except DataMissing as exc:
        print(exc, file=sys.stderr)
        return 1
    from springline.bridge.model import RobotModel
    from springline.bridge.processes import stop as stop_process
    from springline.bridge.zenoh_config import open_session

    path, source = tool_path(sigma)
    if limit is not None:
        path = path[:limit]
    print(f"tool path: {len(path)} nodes, {source}")

    bridge_port, mock_port, my_port = free_port(), free_port(), free_port()
    cli = [sys.executable, "-c", "from springline.cli.main import app; app()"]
    bridge = subprocess.Popen(
        [*cli, "bridge", "--robot", "jaco2", "--driver", "mock",
         "--listen", f"tcp/127.0.0.1:{bridge_port}"]
    )  # fmt: skip
    mock = subprocess.Popen(
        [*cli, "mock-robot", "--robot", "jaco2", "--listen", f"tcp/127.0.0.1:{mock_port}",
         "--connect", f"tcp/127.0.0.1:{bridge_port}", "--initial", ",".join(map(str, q0))]
    )  # fmt: skip
    session = open_session([f"tcp/127.0.0.1:{my_port}"], [f"tcp/127.0.0.1:{bridge_port}"])
    lock = threading.Lock()
    last_state: list[dict] = []
    statuses: list[dict] = []

    def on_state(sample) -> None:
        with lock:
            last_state[:] = [json.loads(sample.payload.to_bytes())]

    def on_status(sample) -> None:
        msg = json.loads(sample.payload.to_bytes())
        with lock:
            statuses.append(msg)
        if msg["state"] != "running" or msg["seq"] % 10 == 0:
            err = msg.get("tracking_error")
            err_txt = "" if err is None else f", tracking {err * 1e3:.3f} mm"
            print(f"  {msg['state']:8s} {msg['progress'] * 100:5.1f} %{err_txt} {msg['message']}")

    subs = [
        session.declare_subscriber("springline/v1/robots/jaco2/joint_state", on_state),
        session.declare_subscriber("springline/v1/robots/jaco2/status", on_status),
    ]
    try:
        deadline = time.monotonic() + 120
        wanted = {"springline/v1/alive/bridge/jaco2", "springline/v1/alive/robot/jaco2"}
        while True:
            alive = {
                str(r.ok.key_expr)
                for r in session.liveliness().get("springline/v1/alive/**", timeout=1.0)
                if r.ok is not None
            }
            with lock:
                ready = wanted <= alive and bool(last_state)
            if ready:
                break
            if time.monotonic() > deadline:
                print("the bridge and the mock robot did not come up")
                return 1
            time.sleep(0.2)
        request = {"reproduction": path.tolist(), "orientation": "free", "speed_scale": speed_scale}
        replies = list(
            session.get(
                "springline/v1/robots/jaco2/execute", payload=json.dumps(request), timeout=30
            )
        )
        if not replies or replies[0].ok is None:
            detail = replies[0].err.payload.to_string() if replies else "no reply"
            print(f"refused: {detail}")
            return 1
        plan = json.loads(replies[0].ok.payload.to_bytes())
        print(
            f"plan {plan['execution']}: {plan['duration']:.1f} s, IK residual "
            f"{plan['max_ik_residual'] * 1e3:.4f} mm, planned in {plan['planning_ms']:.1f} ms"
        )
        while True:
            with lock:
                final = [
                    s
                    for s in statuses
                    if s.get("execution") == plan["execution"]
                    and s["state"] in ("done", "stopped", "fault")
                ]
            if final:
                break
            time.sleep(0.1)
        time.sleep(0.1)
        with lock:
            q = np.array(last_state[0]["position"])
        tool = RobotModel("jaco2").fk_position(q)
        f = final[0]
        miss = np.linalg.norm(tool - path[-1]) * 1e3
        print(
            f"{f['state']}: tool {miss:.3f} mm from the last node; "
            f"stream period p50 {f['period_p50'] * 1e3:.3f} ms, p99 {f['period_p99'] * 1e3:.3f} ms"
        )
        return 0 if f["state"] == "done" else 1
    finally:
        for sub in subs:
            sub.undeclare()
        session.close()
        for proc in (bridge, mock):
            stop_process(proc)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=int, default=None, help="execute only the first N nodes")
    parser.add_argument("--sigma", type=float, default=0.5, help="confidence level sigma_s")
    parser.add_argument("--speed-scale", type=float, default=1.0)
    args = parser.parse_args()
    raise SystemExit(main(args.limit, args.sigma, args.speed_scale))
