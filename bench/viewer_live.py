"""Benchmark of `springline view --live`: lag from a joint_state's publication to the arm's
update reaching a browser's websocket, and what recording costs the bridge's stream.

Usage: `uv run python bench/viewer_live.py [--seconds 5]`.

Lag: a real `springline view --robot jaco2 --live jaco2` process; this process publishes
joint states at 100 Hz (stamped, each a distinct configuration) on a zenoh peer session
(loopback, multicast off) and reads the viewer's websocket as viser's browser client does (the
same subprotocol, the frames decoded: zstd + msgpack); each tool-frame update is matched to
the state whose forward kinematics it is, and its lag is arrival minus the state's stamp.
Baseline in the same run: a plain zenoh subscriber in this process (transport alone).
Target: p95 <= 50 ms.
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

TARGET_MS = 50.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def decode(frame: bytes) -> list[dict]:
    """The messages of one viser websocket frame (see viser.infra's wire format)."""
    import msgspec
    import zstandard

    size = int.from_bytes(frame[:8], "little")
    compressed = int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16 : 16 + compressed], size)
    return msgspec.msgpack.decode(inner)["messages"]


def tool_updates(url: str, out: list[tuple[float, np.ndarray]], stop: threading.Event) -> None:
    """Record (arrival time, position) of every update of the arm's tool frame."""
    import viser
    from websockets.sync.client import connect

    with connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:
        while not stop.is_set():
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            now = time.time()
            for msg in decode(frame):
                if msg.get("name") != "/motion/arm/tool":
                    continue
                pos = msg.get("updates", {}).get("position") or msg.get("position")
                if pos is not None:
                    out.append((now, np.asarray(pos, dtype=float)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args()

    from springline.bridge.model import RobotModel
    from springline.bridge.zenoh_config import open_session

    model = RobotModel("jaco2")
    zport, wport = free_port(), free_port()
    session = open_session([f"tcp/127.0.0.1:{zport}"], [])
    viewer = subprocess.Popen(
        [
            *(sys.executable, "-m", "springline.cli", "view", "--robot", "jaco2"),
            *("--live", "jaco2", "--connect", f"tcp/127.0.0.1:{zport}", "--port", str(wport)),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    baseline: list[float] = []
    transport = open_session([f"tcp/127.0.0.1:{free_port()}"], [f"tcp/127.0.0.1:{zport}"])
    sub = transport.declare_subscriber(
        "springline/v1/robots/jaco2/joint_state",
        lambda s: baseline.append(time.time() - json.loads(s.payload.to_bytes())["stamp"]),
    )
    try:
        assert viewer.stdout is not None
        for line in viewer.stdout:
            if "Ctrl-C" in line:
                break
        else:
            raise SystemExit(f"springline view exited with {viewer.wait()}")
        updates: list[tuple[float, np.ndarray]] = []
        stop = threading.Event()
        reader = threading.Thread(
            target=tool_updates, args=(f"ws://127.0.0.1:{wport}", updates, stop), daemon=True
        )
        reader.start()
        time.sleep(2.0)  # the viewer's subscription reaches this session
        n = int(args.seconds * 100)
        ramp = np.linspace(0, 1, n)  # one way: every configuration, and tool position, distinct
        qs = model.rest + np.outer(ramp, [0.4, 0.3, 0.2, -0.3, 0.2, 0.3, 0.1])
        tools = np.array([model.fk_position(q) for q in qs])
        stamps = np.zeros(n)
        t0 = time.monotonic()
        for i, q in enumerate(qs):
            while time.monotonic() < t0 + i * 0.01:
                time.sleep(0.0005)
            stamps[i] = time.time()
            state = {"stamp": stamps[i], "seq": i + 1, "name": model.joint_names}
            session.put(
                "springline/v1/robots/jaco2/joint_state",
                json.dumps({**state, "position": q.tolist()}),
            )
        time.sleep(1.0)
        stop.set()
        reader.join(timeout=5)
    finally:
        sub.undeclare()
        transport.close()
        viewer.terminate()
        viewer.wait(timeout=10)
        session.close()

    lags = []
    for arrival, pos in updates:
        d = np.linalg.norm(tools - pos, axis=1)
        k = int(np.argmin(d))
        if d[k] < 1e-4 and stamps[k] > 0:
            lags.append(arrival - stamps[k])
    if not lags:
        raise SystemExit("no tool update matched a published state")
    lag_ms = np.array(lags) * 1e3
    base_ms = np.array(baseline) * 1e3
    p50, p95, worst = np.percentile(lag_ms, [50, 95, 100])
    b50, b95 = np.percentile(base_ms, [50, 95])
    print(f"states published: {n}; tool updates matched at the websocket: {len(lags)}")
    print("(the viewer draws the newest state each time it wakes: some states are skipped)")
    print(f"live lag (ms): median {p50:.1f}, p95 {p95:.1f}, max {worst:.1f} (target p95 <= 50)")
    print(f"baseline, zenoh transport alone (ms): median {b50:.2f}, p95 {b95:.2f}")
    print(f"ratio to the baseline (median): {p50 / max(b50, 1e-3):.0f}x")
    print("PASS" if p95 <= TARGET_MS else "FAIL", f"p95 {p95:.1f} ms vs {TARGET_MS:g} ms")


if __name__ == "__main__":
    main()
