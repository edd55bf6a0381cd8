"""Benchmark of `springline bridge --record`: what recording costs the stream.

Usage: `uv run python bench/recording.py [--nodes 2000] [--runs 2]`.

A mock robot and a bridge run as their own processes on loopback (zenoh peers, multicast
off, explicit endpoints); the same tool path (a long one: its plan is the largest message the
recorder encodes, while the stream runs) is executed without and with `--record`, alternately,
and the stream periods the bridge measured (its final status) are printed side by side with
the ratio to the run without recording. The recordings' message counts are checked against
the commands the bridge reports.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def springline(*args: str) -> list[str]:
    return [sys.executable, "-m", "springline.cli", *args]


def run(nodes: int, record: Path | None) -> dict:
    """One execution on a fresh bridge and mock robot; the final status."""
    from springline.bridge.model import RobotModel
    from springline.bridge.zenoh_config import open_session

    bport = free_port()
    bridge_args = ["bridge", "--listen", f"tcp/127.0.0.1:{bport}", "--watchdog", "0.4"]
    if record is not None:
        bridge_args += ["--record", str(record)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = [
        subprocess.Popen(springline(*bridge_args), env=env, stderr=subprocess.DEVNULL),
        subprocess.Popen(
            springline(
                "mock-robot",
                "--listen",
                f"tcp/127.0.0.1:{free_port()}",
                "--connect",
                f"tcp/127.0.0.1:{bport}",
                "--command-timeout",
                "0.3",
            ),
            env=env,
            stderr=subprocess.DEVNULL,
        ),
    ]
    session = open_session([f"tcp/127.0.0.1:{free_port()}"], [f"tcp/127.0.0.1:{bport}"])
    statuses: list[dict] = []
    states: list[dict] = []
    subs = [
        session.declare_subscriber(
            "springline/v1/robots/jaco2/status",
            lambda s: statuses.append(json.loads(s.payload.to_bytes())),
        ),
        session.declare_subscriber(
            "springline/v1/robots/jaco2/joint_state",
            lambda s: states.append(json.loads(s.payload.to_bytes())),
        ),
    ]
    try:
        deadline = time.monotonic() + 120
        while not (states and statuses) and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(1.0)
        model = RobotModel("jaco2")
        p0 = model.fk_position(np.array(states[-1]["position"]))
        s = np.linspace(0, 2 * np.pi, nodes)
        path = p0 + np.c_[0.08 * np.sin(s), 0.08 * (1 - np.cos(s)), -0.03 * np.sin(2 * s)]
        body = {"reproduction": path.tolist(), "orientation": "free", "sample_hz": 100.0}
        execution = None
        for reply in session.get(
            "springline/v1/robots/jaco2/execute", payload=json.dumps(body), timeout=60
        ):
            if reply.ok is None:
                raise SystemExit(f"refused: {reply.err.payload.to_bytes().decode()}")
            execution = json.loads(reply.ok.payload.to_bytes())["execution"]
        while time.monotonic() < deadline + 120:
            final = [
                x
                for x in statuses
                if x.get("execution") == execution and x["state"] in ("done", "stopped", "fault")
            ]
            if final:
                return final[0]
            time.sleep(0.1)
        raise SystemExit("the execution did not end")
    finally:
        for sub in subs:
            sub.undeclare()
        session.close()
        for proc in procs:
            proc.terminate()
            proc.wait(timeout=30)


def count(path: Path, topic: str) -> int:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages(topics=[topic]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--nodes", type=int, default=2000)
    parser.add_argument("--runs", type=int, default=2)
    args = parser.parse_args()
    rows: dict[str, list[dict]] = {"without": [], "with --record": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            rows["without"].append(run(args.nodes, None))
            folder = Path(tmp) / f"run{k}"
            final = run(args.nodes, folder)
            rows["with --record"].append(final)
            (file,) = folder.glob("*.mcap")
            recorded = count(file, "/springline/jaco2/joint_command")
            print(f"run {k}: commands {final['commands']}, recorded {recorded}", flush=True)
            assert recorded == final["commands"], "a command is missing from the recording"
    base = None
    print(f"{'':16}{'state':>8}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}")
    for name, finals in rows.items():
        for f in finals:
            print(
                f"{name:16}{f['state']:>8}{f['period_p50'] * 1e3:9.3f}{f['period_p99'] * 1e3:9.3f}"
                f"{f['period_max'] * 1e3:9.3f}"
            )
        p99 = float(np.median([f["period_p99"] for f in finals]))
        if base is None:
            base = p99
        print(f"{name}: median p99 {p99 * 1e3:.3f} ms, ratio to without {p99 / base:.3f}")


if __name__ == "__main__":
    main()
