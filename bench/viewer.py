"""Benchmark of `springline view`'s two targets of issue 16, read at the websocket as viser's
browser client reads it (subprotocol `viser-v<version>`, frames decoded: zstd + msgpack).

Usage: `uv run python bench/viewer.py [--starts 5] [--moves 10]`.

1. Start: a real `springline view problem.json --port P` process (the paper's 2-D obstacle
   problem, which the view solves, with its family at the default levels); this process
   connects to its websocket again and again until it answers, then reads until every scene
   node the viewer adds for that problem has arrived (demonstrations, obstacles and labels,
   the reproduction's line and node clouds, constraint balls and labels, critical nodes).
   Figure: spawn -> scene received. Baseline in the same run, interleaved: a bare `python -c`
   that starts a viser.ViserServer and adds one point cloud, measured the same way.
   Target: <= 2 s.
2. Slider: a real `springline view` process on a 5,000-node problem with an obstacle and five
   confidence levels (so the σ_s slider exists); over the websocket this process sends the
   GuiUpdateMessage viser's client sends when a slider moves ({"value": x} for the slider's
   uuid, read from the GuiSliderMessage the server sent) and times until the last scene node
   of the redraw for the new level (`/critical`) has arrived. Baseline in the same run: the
   same with a 50-node problem. Target: <= 200 ms.

Not included: the browser's own decoding and WebGL drawing (this reads the wire the page reads,
not its pixels; tests/viewer/test_browser.py checks the drawn page), nor page and asset load.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from viewer_live import decode, free_port  # the websocket reading of bench/viewer_live.py

if TYPE_CHECKING:
    from websockets.sync.client import ClientConnection

    from springline.schemas import Problem

START_TARGET_S = 2.0
SLIDER_TARGET_MS = 200.0
LEVELS = "0,0.25,0.5,0.75,1"

BARE_VISER = (
    "import time, numpy as np, viser\n"
    "s = viser.ViserServer(host='127.0.0.1', port={port}, verbose=False)\n"
    "s.scene.add_point_cloud('/cloud', np.zeros((1, 3)), (255, 0, 0), point_size=0.1)\n"
    "time.sleep(3600)\n"
)


CAMERA = __import__("msgspec").msgpack.encode(
    {
        "type": "ViewerCameraMessage",
        "wxyz": (1.0, 0.0, 0.0, 0.0),
        "position": (0.0, 0.0, 3.0),
        "fov": 1.3,
        "near": 0.01,
        "far": 1000.0,
        "image_height": 800,
        "image_width": 1280,
        "look_at": (0.0, 0.0, 0.0),
        "up_direction": (0.0, 1.0, 0.0),
    }
)
"""The camera message viser's client sends on connecting (the server registers the client,
and runs GUI callbacks for it, only after this)."""


def connect_until_up(port: int, deadline: float) -> ClientConnection:
    """Connect to viser's websocket as its client does, retrying until the server answers."""
    import viser
    from websockets.sync.client import connect

    while True:
        try:
            return connect(
                f"ws://127.0.0.1:{port}",
                subprotocols=[f"viser-v{viser.__version__}"],
                max_size=None,
                open_timeout=2,
            )
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.01)


def read_until(
    ws: ClientConnection,
    names: set[str],
    deadline: float,
    seen: list[dict] | None = None,
    size: list[int] | None = None,
) -> float:
    """Read frames until a scene node of every name in `names` has been created (its
    add message, the one with its props, not a later pose or visibility message); the time."""
    left = set(names)
    while left:
        frame = ws.recv(timeout=max(0.01, deadline - time.monotonic()))
        now = time.monotonic()
        if size is not None:
            size.append(len(frame))
        for msg in decode(frame):
            if seen is not None:
                seen.append(msg)
            if "props" in msg:
                left.discard(msg.get("name"))
        if not left:
            return now
    return time.monotonic()


def scene_names(problem: Problem) -> set[str]:
    """The scene nodes the viewer adds for `problem` (see springline.viewer.app)."""
    from springline.viewer.app import _safe

    names = {"/reproduction/line", "/reproduction/nodes", "/reproduction/nodes_free", "/critical"}
    names |= {f"/demonstrations/{k}" for k in range(len(problem.demonstrations))}
    for o in problem.obstacles:
        names |= {f"/obstacles/{_safe(o.id)}", f"/obstacle_labels/{_safe(o.id)}"}
    for c in problem.constraints:
        names |= {f"/constraints/{_safe(c.id)}", f"/constraint_labels/{_safe(c.id)}"}
    return names


def springline_exe() -> list[str]:
    """The `springline` command of this environment (the module when no script is found)."""
    exe = shutil.which("springline", path=str(Path(sys.executable).parent))
    return [exe] if exe else [sys.executable, "-m", "springline.cli"]


def time_start(cmd: list[str], port: int, names: set[str], timeout: float = 60.0) -> float:
    """Seconds from spawning `cmd` to every scene node in `names` arriving at a client."""
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        with connect_until_up(port, t0 + timeout) as ws:
            t1 = read_until(ws, names, t0 + timeout)
        return t1 - t0
    except Exception as exc:
        proc.terminate()
        err = proc.communicate(timeout=10)[1].decode(errors="replace")[-800:]
        raise SystemExit(f"{cmd[:3]}: {exc!r}\n{err}") from exc
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def box_problem(nodes: int) -> Problem:
    """2-D: an arc over a box, pulled down by a via point so that nodes near the box are
    critical and every level of the family differs (tests/viewer/problems.py's scene, at
    `nodes` nodes)."""
    from springline.schemas import Problem

    x = np.linspace(0, 2, 30)
    y = 0.6 * np.sin(np.pi * x / 2)
    return Problem.model_validate(
        {
            "demonstrations": [{"points": np.c_[x, y].tolist()}],
            "nodes": nodes,
            "stretch": 2.0 * nodes / 40,  # weights grow with the nodes: at any resolution the
            "bend": 4.0 * (nodes / 40) ** 2,  # via pulls the arc onto the box (critical nodes)
            "constraints": [
                {"id": "start", "node": 0, "center": [0.0, 0.0]},
                {"id": "via", "node": 7 * nodes // 40, "center": [0.45, -0.05], "radius": 0.03},
                {"id": "goal", "node": -1, "center": [2.0, 0.0], "radius": 0.01},
            ],
            "obstacles": [{"id": "box", "kind": "box", "min": [0.9, 0.0], "max": [1.3, 0.5]}],
            "obstacle_confidence": 0.5,
        }
    )


class SliderSession:
    """A `springline view` process and one websocket client on it, holding the σ_s slider."""

    def __init__(self, path: Path, problem: Problem) -> None:
        self.port = free_port()
        self.names = scene_names(problem)
        self.proc = subprocess.Popen(
            [*springline_exe(), "view", str(path), "--port", str(self.port), "--levels", LEVELS],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        self.ws = connect_until_up(self.port, time.monotonic() + 120)
        seen: list[dict] = []
        read_until(self.ws, self.names, time.monotonic() + 120, seen)
        sliders = [m for m in seen if m.get("type") == "GuiSliderMessage"]
        if not sliders:
            raise SystemExit("the view sent no slider (no family?)")
        self.uuid, self.value = sliders[0]["uuid"], float(sliders[0]["value"])
        self.ws.send(CAMERA)  # the browser's first message: viser counts the client from it

    def move(self, value: float) -> float:
        """Send the slider's move as viser's client does; ms until `/critical` is redrawn."""
        import msgspec

        while True:  # what is still on the wire from before (the last redraw's tail)
            try:
                self.ws.recv(timeout=0.05)
            except TimeoutError:
                break
        msg = {"type": "GuiUpdateMessage", "uuid": self.uuid, "updates": {"value": value}}
        t0 = time.monotonic()
        self.ws.send(msgspec.msgpack.encode(msg))
        size: list[int] = []
        t1 = read_until(self.ws, {"/critical"}, t0 + 30, size=size)
        self.value = value
        self.bytes = sum(size)
        return (t1 - t0) * 1e3

    def close(self) -> None:
        self.ws.close()
        self.proc.terminate()
        self.proc.wait(timeout=10)


def row(name: str, xs: list[float], base: list[float], unit: str, target: str) -> str:
    med, p90 = np.median(xs), np.percentile(xs, 90)
    b = np.median(base)
    return (
        f"| {name} | {med:.{2 if unit == 's' else 0}f} {unit} | {p90:.{2 if unit == 's' else 0}f}"
        f" {unit} | {b:.{2 if unit == 's' else 0}f} {unit} | {med / b:.1f}x | {target} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--starts", type=int, default=5, help="starts of each kind")
    parser.add_argument("--moves", type=int, default=10, help="slider moves of each size")
    args = parser.parse_args()

    from springline.engine.examples import obstacle_problem

    tmp = Path(tempfile.mkdtemp(prefix="springline-bench-viewer-"))
    problem = obstacle_problem()
    problem_json = tmp / "problem.json"
    problem_json.write_text(problem.model_dump_json())
    names = scene_names(problem)

    view_s: list[float] = []
    bare_s: list[float] = []
    for _ in range(args.starts):  # interleaved: the same load on both
        port = free_port()
        cmd = [*springline_exe(), "view", str(problem_json), "--port", str(port)]
        view_s.append(time_start(cmd, port, names))
        port = free_port()
        bare = [sys.executable, "-c", BARE_VISER.format(port=port)]
        bare_s.append(time_start(bare, port, {"/cloud"}))
        print(f"  start: view {view_s[-1]:.2f} s, bare viser {bare_s[-1]:.2f} s", flush=True)

    sessions = {}
    for n in (5000, 50):
        p = box_problem(n)
        path = tmp / f"box{n}.json"
        path.write_text(json.dumps(p.model_dump(mode="json")))
        sessions[n] = SliderSession(path, p)
    moves: dict[int, list[float]] = {5000: [], 50: []}
    values = [float(v) for v in LEVELS.split(",")]
    try:
        for i in range(args.moves):  # interleaved; each move goes to another level
            for n, s in sessions.items():
                target = values[(values.index(s.value) + 1 + i % 3) % len(values)]
                moves[n].append(s.move(target))
            print(f"  move: 5000 nodes {moves[5000][-1]:.0f} ms, 50 nodes {moves[50][-1]:.0f} ms")
    finally:
        for s in sessions.values():
            s.close()
        shutil.rmtree(tmp, ignore_errors=True)

    print()
    print("| figure | median | p90 | baseline (median) | ratio | target |")
    print("|---|---|---|---|---|---|")
    print(
        row(
            f"`springline view problem.json`: spawn -> scene received ({problem.n_nodes} nodes)",
            view_s,
            bare_s,
            "s",
            "<= 2 s",
        )
    )
    print(
        row(
            "slider move -> redraw received, 5,000 nodes (baseline: 50 nodes)",
            moves[5000],
            moves[50],
            "ms",
            "<= 200 ms",
        )
    )
    print(
        f"start: {args.starts} runs each, baseline a bare viser.ViserServer + one point cloud;"
        f" slider: {args.moves} moves each, the redraw {sessions[5000].bytes / 1e3:.0f} kB on the"
        f" wire at 5,000 nodes, {sessions[50].bytes / 1e3:.0f} kB at 50"
    )
    start_ok = float(np.median(view_s)) <= START_TARGET_S
    move_ok = float(np.median(moves[5000])) <= SLIDER_TARGET_MS
    print("start:", "PASS" if start_ok else "FAIL", "| slider:", "PASS" if move_ok else "FAIL")


if __name__ == "__main__":
    main()
