"""Benchmark of the robot bridge: FK accuracy, IK per waypoint and its success on feasible
pose paths, the duration of planned motions against TOPP-RA (velocity + acceleration limits,
on a cubic spline through the plan's start and joint nodes, computed in the same run) at 10,
50, 150 and 300 nodes of the same paths, the largest tool deviation at 1 kHz, planning time,
streaming period jitter at 100 Hz, latency from execute to first command, resident memory.

Usage: `uv run python bench/bridge.py [--seconds 10] [--load auto|engine|numpy|none]
[--only kinematics|random|streaming]`.

The streaming part starts a mock robot and a bridge as their own processes on loopback (zenoh
peers, multicast off, explicit endpoints), executes a path, and reads the jitter the bridge
measured from its final status. `--load` keeps the other core busy meanwhile: with the engine
solving a problem in a loop when it is available (`engine`), else a numpy busy loop.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from springline.engine.examples import find_data_dir

DATA = find_data_dir()  # the repository's data/ (or $SPRINGLINE_DATA)
TARGETS = {
    "fk_mean_mm": 1.0,
    "fk_max_mm": 2.0,
    "ik_ms_per_waypoint": 0.5,
    "ik_success": 100.0,
    "dev_mm": 1.0,
    "rot_deg": 0.5,
    "period_p99_dev_ms": 1.0,
    "rss_mb": 200.0,
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def recordings() -> list[tuple[np.ndarray, np.ndarray]]:
    """(joints, positions) of both Jaco2 recordings, or [] when the data folder is absent."""
    if DATA is None:
        return []
    files = [DATA / "jaco_box_pushing.h5", DATA / "jaco_box_reaching.h5"]
    if not all(f.is_file() for f in files):
        return []
    import h5py

    out = []
    for f in files:
        with h5py.File(f, "r") as h:
            out.append(
                (
                    np.array(h["joint_state_info/joint_positions"]),
                    np.array(h["cartesian_info/positions"]),
                )
            )
    return out


def arc(model, n: int, radius: float = 0.1) -> np.ndarray:
    """A smooth tool path of n nodes from the rest posture (an arc of a circle)."""
    p = model.fk_position(model.rest)
    a = np.linspace(0, 1.5 * np.pi, n)
    return p + radius * np.stack([np.zeros(n), np.sin(a), 1 - np.cos(a)], axis=1)


def wavy(model, seed: int, n: int) -> np.ndarray:
    """A random smooth tool path (three harmonics per axis) of n nodes from the rest posture."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n)[:, None]
    k = np.arange(1, 4)[None, :]
    amp = rng.uniform(-0.08, 0.08, (3, 3)) / k.T
    ph = rng.uniform(0, 2 * np.pi, (3, 3))
    out = np.zeros((n, 3))
    for d in range(3):
        out[:, d] = (amp[:, d] * (np.sin(np.pi * k * s + ph[:, d]) - np.sin(ph[:, d]))).sum(1)
    return model.fk_position(model.rest) + out


def toppra_duration(model, start: np.ndarray, nodes: np.ndarray, limits) -> tuple[float, float]:
    """TOPP-RA (velocity + acceleration limits) on a cubic spline through start and nodes, and
    how far (m) that spline's tool strays from the polyline through the nodes' tools."""
    import logging

    import toppra
    import toppra.algorithm
    import toppra.constraint

    logging.getLogger("toppra").setLevel(logging.WARNING)
    way = np.vstack([start, nodes])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(way, axis=0), axis=1) > 1e-9])
    way = way[keep]
    path = toppra.SplineInterpolator(np.linspace(0, 1, len(way)), way)
    vel = toppra.constraint.JointVelocityConstraint(
        np.stack([-limits.velocity, limits.velocity], 1)
    )
    acc = toppra.constraint.JointAccelerationConstraint(
        np.stack([-limits.acceleration, limits.acceleration], 1)
    )
    duration = float("nan")
    for count in (max(400, 4 * len(way)), 1000, 2000):  # TOPP-RA may fail on a coarse grid
        algo = toppra.algorithm.TOPPRA(
            [vel, acc],
            path,
            parametrizer="ParametrizeConstAccel",
            gridpoints=np.linspace(0, 1, count),
        )
        traj = algo.compute_trajectory(0, 0)
        if traj is not None:
            duration = float(traj.duration)
            break
    from springline.bridge.kinematics import BatchFK
    from springline.bridge.path import Polyline

    fk = BatchFK(model.model, model.tool_id)
    tools = fk(way)[0]
    ss = np.linspace(0, 1, 20 * len(way))
    poly = Polyline(tools)
    stray = poly.nearest(fk(path(ss))[0], ss * poly.length, poly.length)[0].max()
    return duration, float(stray)


def own_path_toppra(trajectory, limits) -> float:
    """TOPP-RA (velocity + acceleration limits) along the plan's own joint path (the spline
    the motion follows): the time law alone against the time-optimal one without jerk."""
    import logging

    import toppra
    import toppra.algorithm
    import toppra.constraint

    logging.getLogger("toppra").setLevel(logging.WARNING)
    spline = trajectory.motions[-1].spline
    ss = np.linspace(spline.t[0], spline.t[-1], 600)
    path = toppra.SplineInterpolator(ss, spline(ss))
    vel = toppra.constraint.JointVelocityConstraint(
        np.stack([-limits.velocity, limits.velocity], 1)
    )
    acc = toppra.constraint.JointAccelerationConstraint(
        np.stack([-limits.acceleration, limits.acceleration], 1)
    )
    algo = toppra.algorithm.TOPPRA(
        [vel, acc],
        path,
        parametrizer="ParametrizeConstAccel",
        gridpoints=np.linspace(ss[0], ss[-1], 1200),
    )
    traj = algo.compute_trajectory(0, 0)
    return float("nan") if traj is None else float(traj.duration)


def bench_kinematics(rows: list[tuple[str, str, float | None]]) -> None:
    from springline.bridge.ik import IKError, solve_path
    from springline.bridge.model import RobotModel, quaternion_xyzw
    from springline.bridge.planner import PlanningError, plan_execution
    from springline.schemas.robot import ExecuteRequest

    model = RobotModel("jaco2")
    recs = recordings()
    if recs:
        err = np.concatenate([np.linalg.norm(model.fk_path(q) - p, axis=1) for q, p in recs])
        rows.append(("FK error vs recordings, mean (mm)", f"{err.mean() * 1e3:.3f}", "fk_mean_mm"))
        rows.append(("FK error vs recordings, max (mm)", f"{err.max() * 1e3:.3f}", "fk_max_mm"))
    path = arc(model, 100)
    times = []
    for _ in range(10):
        t = time.perf_counter()
        solve_path(model, path, model.rest)
        times.append((time.perf_counter() - t) * 1e3 / len(path))
    rows.append(("IK per waypoint, warm-started arc (ms)", f"{np.median(times):.3f}", "ik_ms"))

    # IK on feasible pose paths: FK of smooth random joint paths (6-D and position only)
    solved = total = 0
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(10, 51))
        amp = rng.uniform(-0.6, 0.6, 7)
        phase = rng.uniform(0, 2 * np.pi, 7)
        s = np.linspace(0, 1, n)[:, None]
        q = np.clip(
            model.rest + amp * (np.sin(np.pi * s + phase) - np.sin(phase)),
            model.limits.lower + 0.01,
            model.limits.upper - 0.01,
        )
        poses = [model.fk(qi) for qi in q]
        pts = np.array([p.translation for p in poses])
        rots = np.array([p.rotation for p in poses])
        for r in (rots, None):
            total += 1
            try:
                solve_path(model, pts, q[0], r)
                solved += 1
            except IKError:
                pass
    rows.append(
        (
            f"IK success, {total} feasible pose paths (%)",
            f"{100 * solved / total:.1f}",
            "ik_success",
        )
    )

    # duration against TOPP-RA, deviation, planning time, over node counts of the same paths
    scale = 0.5
    limits = model.limits.scaled(scale)
    shapes = {"arc": lambda n: arc(model, n)} | {
        f"wavy{i}": (lambda n, i=i: wavy(model, i, n)) for i in range(5)
    }
    ratios: dict[int, list[float]] = {}
    durations: dict[tuple[str, int], float] = {}
    worst_dev = worst_rot = 0.0
    plan_ms: dict[int, list[float]] = {}
    strays: dict[int, list[float]] = {}
    owns: dict[int, list[float]] = {}
    paths: dict[int, list[float]] = {}  # TOPP-RA on the plan's own path / on the baseline's
    for name, shape in shapes.items():
        for n in (10, 50, 150, 300):
            pts = shape(n)
            req = ExecuteRequest(reproduction=pts.tolist(), orientation="hold", speed_scale=scale)
            try:
                planned = plan_execution(model, req, pts, model.rest, "bench")
            except PlanningError as exc:
                rows.append((f"  {name} {n} nodes refused", exc.detail[:60], None))
                continue
            plan = planned.plan
            plan_ms.setdefault(n, []).append(plan.planning_ms)
            ref, stray = toppra_duration(model, model.rest, np.array(plan.joint_path), limits)
            own = own_path_toppra(planned.trajectory, limits)
            if np.isfinite(own):
                owns.setdefault(n, []).append(plan.duration / own)
            if not np.isfinite(ref):
                rows.append((f"  {name} {n} nodes: TOPP-RA found no profile", "", None))
                continue
            ratios.setdefault(n, []).append(plan.duration / ref)
            if np.isfinite(own):
                paths.setdefault(n, []).append(own / ref)
            strays.setdefault(n, []).append(stray)
            durations[name, n] = plan.duration
            worst_dev = max(worst_dev, plan.max_path_deviation)
            worst_rot = max(worst_rot, plan.max_orientation_deviation or 0.0)
    for n, r in ratios.items():
        rows.append(
            (
                f"duration / TOPP-RA, {n} nodes: median (max)",
                f"{np.median(r):.3f} ({np.max(r):.3f})",
                None,
            )
        )
        rows.append((f"  planning, {n} nodes, median (ms)", f"{np.median(plan_ms[n]):.1f}", None))
        if owns.get(n):
            rows.append(
                (
                    f"  duration / TOPP-RA on the plan's own path, {n} nodes: median (max)",
                    f"{np.median(owns[n]):.3f} ({np.max(owns[n]):.3f})",
                    None,
                )
            )
        if paths.get(n):
            rows.append(
                (
                    f"  TOPP-RA on the plan's own path / on the baseline, {n} nodes: median (max)",
                    f"{np.median(paths[n]):.3f} ({np.max(paths[n]):.3f})",
                    None,
                )
            )
        rows.append(
            (
                f"  TOPP-RA's spline off the polyline, {n} nodes, max (mm)",
                f"{np.max(strays[n]) * 1e3:.2f}",
                None,
            )
        )
    dens = [
        durations[k, 300] / durations[k, 10]
        for k in shapes
        if (k, 300) in durations and (k, 10) in durations
    ]
    rows.append(("duration 300 nodes / 10 nodes, max", f"{max(dens):.3f}", None))
    rows.append(("largest tool deviation, 1 kHz (mm)", f"{worst_dev * 1e3:.3f}", "dev_mm"))
    rows.append(("largest orientation deviation (deg)", f"{np.degrees(worst_rot):.3f}", "rot_deg"))
    del quaternion_xyzw


def load_process(kind: str) -> tuple[subprocess.Popen | None, str]:
    """A process that keeps one core busy until killed, and what it runs."""
    if kind == "none":
        return None, "none"
    engine = (
        "import numpy as np\n"
        "from springline.schemas import Problem\n"
        "from springline.engine import solve\n"
        "t = np.linspace(0, 1, 200)\n"
        "demo = np.stack([t, np.sin(3 * t), np.cos(2 * t)], 1).tolist()\n"
        "p = Problem.model_validate({'demonstrations': [{'points': demo}], 'nodes': 200,\n"
        "    'constraints': [{'node': 0, 'center': demo[0]}, {'node': -1, 'center': demo[-1]}]})\n"
        "solve(p)\n"
        "print('engine', flush=True)\n"
        "while True:\n"
        "    solve(p)\n"
    )
    busy = (
        "import numpy as np\nprint('numpy', flush=True)\na = np.random.rand(300, 300)\n"
        "while True:\n    a = np.tanh(a @ a.T / 300)\n"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    if kind in ("auto", "engine"):
        proc = subprocess.Popen(
            [sys.executable, "-c", engine],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env=env,
        )
        line = proc.stdout.readline().strip() if proc.stdout else ""
        if line == "engine":
            return proc, "engine solve loop"
        proc.kill()
        proc.wait()
        if kind == "engine":
            raise SystemExit("the engine is not available (springline.engine.solve)")
    proc = subprocess.Popen(
        [sys.executable, "-c", busy], stdout=subprocess.PIPE, text=True, env=env
    )
    proc.stdout.readline()
    return proc, "numpy busy loop (engine not available)"


def rss_mb(pid: int) -> float:
    """Resident set size of a process (MB), from /proc."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def children_rss(pid: int) -> float:
    """Largest RSS among `pid` and its descendants (the CLI may run under a wrapper)."""
    best = rss_mb(pid)
    for child in Path("/proc").glob("[0-9]*"):
        try:
            stat = (child / "stat").read_text().split()
            if int(stat[3]) == pid:
                best = max(best, children_rss(int(child.name)))
        except (OSError, ValueError, IndexError):
            continue
    return best


def bench_streaming(rows: list, seconds: float, load: str) -> None:
    from springline.bridge.model import RobotModel
    from springline.bridge.processes import stop as stop_process
    from springline.bridge.zenoh_config import open_session

    model = RobotModel("jaco2")
    bp, mp, tp = free_port(), free_port(), free_port()
    cli = [sys.executable, "-c", "from springline.cli.main import app; app()"]
    devnull = subprocess.DEVNULL
    bridge = subprocess.Popen(
        [*cli, "bridge", "--robot", "jaco2", "--driver", "mock", "--listen", f"tcp/127.0.0.1:{bp}"],
        stdout=devnull,
        stderr=devnull,
    )
    mock = subprocess.Popen(
        [
            *cli,
            "mock-robot",
            "--robot",
            "jaco2",
            "--listen",
            f"tcp/127.0.0.1:{mp}",
            "--connect",
            f"tcp/127.0.0.1:{bp}",
        ],
        stdout=devnull,
        stderr=devnull,
    )
    session = open_session([f"tcp/127.0.0.1:{tp}"], [f"tcp/127.0.0.1:{bp}"])
    lock = threading.Lock()
    first_command: list[float] = []
    status: list[dict] = []

    def on_command(sample) -> None:
        with lock:
            if not first_command:
                first_command.append(time.perf_counter())

    def on_status(sample) -> None:
        with lock:
            status.append(json.loads(sample.payload.to_bytes()))

    subs = [
        session.declare_subscriber("springline/v1/robots/jaco2/joint_command", on_command),
        session.declare_subscriber("springline/v1/robots/jaco2/status", on_status),
    ]
    loader = None
    try:
        deadline = time.monotonic() + 120
        while True:
            alive = {
                str(r.ok.key_expr)
                for r in session.liveliness().get("springline/v1/alive/**", timeout=1.0)
                if r.ok is not None
            }
            if {"springline/v1/alive/bridge/jaco2", "springline/v1/alive/robot/jaco2"} <= alive:
                break
            if time.monotonic() > deadline:
                raise SystemExit("bridge and mock robot did not come up")
            time.sleep(0.2)
        time.sleep(1.0)
        loader, what = load_process(load)
        rows.append(("load on the other core: " + what, "", None))
        # A back-and-forth sweep long enough to stream for about `seconds`.
        p = model.fk_position(model.rest)
        s = np.concatenate([np.linspace(0, 1, 25), np.linspace(1, 0, 25)[1:]])
        path = p + np.outer(s, [0.0, 0.12, -0.08])
        reps = max(1, round(seconds / 20))  # one sweep streams for about 20 s
        path = np.vstack([path] + [path[1:]] * (reps - 1))
        body = json.dumps({"reproduction": path.tolist(), "orientation": "hold", "speed_scale": 1})
        t_query = time.perf_counter()
        replies = list(session.get("springline/v1/robots/jaco2/execute", payload=body, timeout=30))
        t_reply = time.perf_counter()
        if not replies or replies[0].ok is None:
            raise SystemExit(f"execute refused: {replies[0].err.payload.to_string()}")
        plan = json.loads(replies[0].ok.payload.to_bytes())
        rss_bridge, rss_mock = 0.0, 0.0
        while True:
            rss_bridge = max(rss_bridge, children_rss(bridge.pid))
            rss_mock = max(rss_mock, children_rss(mock.pid))
            with lock:
                final = [
                    m
                    for m in status
                    if m.get("execution") == plan["execution"]
                    and m["state"] in ("done", "stopped", "fault")
                ]
            if final:
                break
            time.sleep(0.25)
        f = final[0]
        rows.append(
            (
                "streamed execution (s), state",
                f"{plan['duration']:.1f}, {f['state']} {f.get('message', '')}"[:70],
                None,
            )
        )
        rows.append(("execute -> reply (ms)", f"{(t_reply - t_query) * 1e3:.2f}", None))
        with lock:
            latency = (first_command[0] - t_query) * 1e3 if first_command else float("nan")
        rows.append(("execute -> first command (ms)", f"{latency:.2f}", None))
        rows.append(("  of which planning in the bridge (ms)", f"{plan['planning_ms']:.2f}", None))
        for key, name in (("period_p50", "p50"), ("period_p99", "p99"), ("period_max", "max")):
            target = "period" if name == "p99" else None
            rows.append((f"stream period {name} at 100 Hz (ms)", f"{f[key] * 1e3:.3f}", target))
        rows.append(("tracking error at the end (mm)", f"{f['tracking_error'] * 1e3:.4f}", None))
        rows.append(("bridge RSS while streaming (MB)", f"{rss_bridge:.0f}", "rss"))
        rows.append(("mock robot RSS while streaming (MB)", f"{rss_mock:.0f}", "rss"))
    finally:
        if loader is not None:
            loader.kill()
            loader.wait()
        for sub in subs:
            sub.undeclare()
        session.close()
        for proc in (bridge, mock):
            stop_process(proc)


def verdict(label: str, value: str, target: str | None) -> str:
    """`ok` / `MISSED` with the ratio to the target, for the rows that have one."""
    if target is None:
        return ""
    v = float(value)
    if target == "period":
        dev = abs(v - 10.0)
        limit = TARGETS["period_p99_dev_ms"]
        return (
            f"{'ok' if dev <= limit else 'MISSED'} (|p99 - 10| = {dev:.3f} ms, target <= {limit})"
        )
    key = {
        "ik_ms": "ik_ms_per_waypoint",
        "rss": "rss_mb",
    }.get(target, target)
    limit = TARGETS[key]
    if key == "ik_success":
        return f"{'ok' if v >= limit else 'MISSED'} (target {limit} %)"
    return f"{'ok' if v <= limit else 'MISSED'} ({v / limit:.2f} x target {limit})"


def bench_random_paths(rows: list, count: int) -> None:
    """Plan `count` random feasible pose paths (FK of smooth random joint paths, 10-300 nodes,
    random speed scale, orientation free or along the path) and count, at 1 kHz, the samples
    past a joint limit and past the path tolerance (Pinocchio's FK, every 5th sample)."""
    from springline.bridge.model import RobotModel, quaternion_xyzw
    from springline.bridge.path import Polyline
    from springline.bridge.planner import PlanningError, plan_execution
    from springline.schemas.robot import ExecuteRequest

    model = RobotModel("jaco2")
    rng = np.random.default_rng(2026)
    refused = over_limit = off_path = samples = 0
    worst = 0.0
    t0 = time.perf_counter()
    for _ in range(count):
        n = int(rng.integers(10, 301))
        span = rng.uniform(0.05, 0.5)
        s = np.linspace(0, 1, n)[:, None]
        amp, phase = rng.uniform(-span, span, (2, 7)), rng.uniform(0, 2 * np.pi, (2, 7))
        q = model.rest + sum(
            amp[i] * (np.sin(np.pi * (i + 1) * s + phase[i]) - np.sin(phase[i])) for i in range(2)
        )
        q = np.clip(q, model.limits.lower + 0.05, model.limits.upper - 0.05)
        poses = [model.fk(qi) for qi in q]
        pts = np.array([p.translation for p in poses])
        orientation = (
            "free"
            if rng.random() < 0.5
            else {"quaternions": [quaternion_xyzw(p.rotation).tolist() for p in poses]}
        )
        scale = float(rng.uniform(0.05, 1.0))
        req = ExecuteRequest(reproduction=pts.tolist(), orientation=orientation, speed_scale=scale)
        try:
            planned = plan_execution(model, req, pts, q[0], "bench")
        except PlanningError:
            refused += 1
            continue
        traj = planned.trajectory
        lim = model.limits.scaled(scale)
        t = np.append(np.arange(0.0, traj.duration, 1e-3), traj.duration)
        qs, v, a, j = traj.evaluate(t)
        bad = (
            np.any(np.abs(v) > lim.velocity * (1 + 1e-9), axis=1)
            | np.any(np.abs(a) > lim.acceleration * (1 + 1e-9), axis=1)
            | np.any(np.abs(j) > lim.jerk * (1 + 1e-9), axis=1)
            | np.any((qs < model.limits.lower) | (qs > model.limits.upper), axis=1)
        )
        over_limit += int(bad.sum())
        samples += len(t)
        tool = model.fk_path(qs[::5])
        poly = Polyline(pts)
        dist = poly.nearest(tool, np.zeros(len(tool)), poly.length)[0]
        off_path += int((dist > req.path_tolerance).sum())
        worst = max(worst, float(dist.max()))
    rows.append((f"random paths planned ({count}, 10-300 nodes), refused", f"{refused}", None))
    rows.append(("  samples at 1 kHz past a joint limit", f"{over_limit} of {samples}", None))
    rows.append(("  samples off the path by > path_tolerance", f"{off_path}", None))
    rows.append(("  largest tool deviation (mm)", f"{worst * 1e3:.3f}", "dev_mm"))
    rows.append(("  wall time (s)", f"{time.perf_counter() - t0:.1f}", None))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="streaming duration")
    parser.add_argument("--load", default="auto", choices=["auto", "engine", "numpy", "none"])
    parser.add_argument("--no-stream", action="store_true", help="skip the streaming part")
    parser.add_argument("--paths", type=int, default=1000, help="random paths to plan and check")
    parser.add_argument(
        "--only",
        choices=["kinematics", "random", "streaming"],
        help="run one part only (kinematics: FK, IK, durations against TOPP-RA, planning time)",
    )
    args = parser.parse_args()
    rows: list[tuple[str, str, str | None]] = []
    if args.only in (None, "kinematics"):
        bench_kinematics(rows)
    if args.paths and args.only in (None, "random"):
        bench_random_paths(rows, args.paths)
    if not args.no_stream and args.only in (None, "streaming"):
        bench_streaming(rows, args.seconds, args.load)
    width = max(len(r[0]) for r in rows)
    print(f"{'measure'.ljust(width)}  {'value':>12}  against target")
    for label, value, target in rows:
        print(f"{label.ljust(width)}  {value:>12}  {verdict(label, value, target)}")


if __name__ == "__main__":
    main()
