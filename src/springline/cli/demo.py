"""`springline demo`: the whole system on loopback, then the paper's box-opening task.

Starts the service, the bridge and the mock robot as their own processes (zenoh peers on
explicit 127.0.0.1 endpoints, multicast scouting off), stores the real Jaco2 box-opening
demonstration as a skill over HTTP, reproduces it with the paper's constraints (stored
with the skill), has the bridge execute the stored reproduction on the mock robot, and
writes a report (JSON and plots) of what happened. With `--service-url` and `--connect` it
runs against a stack that is already up instead (docker/compose.yaml's, or the same processes
started by hand: docs/deploy.md), on the arm `--robot-id`.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

if TYPE_CHECKING:
    from collections.abc import Callable

    import numpy as np

    from .demo_report import DemoRun


def register(app: typer.Typer) -> None:
    """Add `demo` to `app`."""

    @app.command()
    def demo(
        output: Annotated[Path, typer.Option("--output", "-o", help="Report folder.")] = Path(
            "out/demo"
        ),
        sigma: Annotated[float, typer.Option(help="Constraint confidence sigma in [0, 1].")] = 0.5,
        speed: Annotated[float, typer.Option(help="Speed scale in (0, 1].")] = 1.0,
        timeout: Annotated[float, typer.Option(help="Seconds to wait for the motion.")] = 180.0,
        service_url: Annotated[
            str | None,
            typer.Option(
                "--service-url",
                help="Run against this running service (e.g. the compose stack's) instead of "
                "starting one; needs --connect.",
            ),
        ] = None,
        connect: Annotated[
            list[str] | None,
            typer.Option(
                "--connect", help="With --service-url: zenoh endpoint of the stack (its router)."
            ),
        ] = None,
        robot_id: Annotated[
            str, typer.Option("--robot-id", help="The jaco2 arm's --robot-id (its keys).")
        ] = "jaco2",
        token: Annotated[
            str | None,
            typer.Option(envvar="SPRINGLINE_TOKEN", help="With --service-url: REST bearer token."),
        ] = None,
        record: Annotated[
            Path | None,
            typer.Option(
                "--record",
                help="The bridge records the execution into an MCAP file (ROS 2 types) in this "
                "folder (not with --service-url: record on that stack's bridge).",
            ),
        ] = None,
        quiet: Annotated[
            bool,
            typer.Option(
                "--quiet", "-q", help="No spinners for the stages, no bar on standard error."
            ),
        ] = False,
    ) -> None:
        """Service + bridge + mock robot on loopback (or a running stack: --service-url and
        --connect), then the box-opening task end to end. On a terminal's standard error: a
        spinner for each stage (starting the stack, waiting for the robot, storing and
        reproducing the skill) and a bar of the execution's progress and tracking error."""
        if (service_url is None) != (not connect):
            typer.echo("the demo takes --service-url and --connect together", err=True)
            raise typer.Exit(2)
        if record is not None and service_url is not None:
            typer.echo("--record needs the demo's own bridge: not with --service-url", err=True)
            raise typer.Exit(2)
        attach = None if service_url is None else Attach(service_url, connect or [], token)
        code = run_demo(
            output,
            sigma=sigma,
            speed=speed,
            timeout=timeout,
            attach=attach,
            robot_id=robot_id,
            record=record,
            quiet=quiet,
        )
        raise typer.Exit(code)


@dataclass(frozen=True)
class Attach:
    """A running stack to use instead of starting one: its service URL and zenoh endpoints."""

    service_url: str
    connect: list[str]
    token: str | None = None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def _wait(what: str, ready, timeout: float, procs: dict[str, subprocess.Popen]) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for name, proc in procs.items():
            if proc.poll() is not None:
                raise RuntimeError(f"{name} exited with code {proc.returncode} (see its log)")
        if ready():
            return
        time.sleep(0.2)
    raise RuntimeError(f"timed out after {timeout:.0f} s waiting for {what}")


def _service_ready(base: str, procs: dict[str, subprocess.Popen]) -> None:
    """Wait (60 s) until the service at `base` reports ready."""
    import httpx

    def ready() -> bool:
        try:
            return httpx.get(f"{base}/readyz", timeout=1.0).status_code == 200
        except httpx.HTTPError:
            return False

    _wait(f"the service at {base}", ready, 60.0, procs)


def _start_stack(
    stack: ExitStack,
    output: Path,
    procs: dict[str, subprocess.Popen],
    q0: np.ndarray,
    robot_id: str = "jaco2",
    record: Path | None = None,
) -> tuple[str, Any]:
    """Start the service, the bridge and the mock robot (at `q0`) on loopback, each its own
    process stopped by `stack`: the service's URL and a zenoh session reaching all three."""
    from springline.bridge.processes import stop as stop_process
    from springline.bridge.zenoh_config import open_session

    http_port, service_z, bridge_z, robot_z, me_z = (_free_port() for _ in range(5))
    cmd = [sys.executable, "-m", "springline.cli"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}

    def spawn(name: str, *args: str) -> None:
        log = stack.enter_context((output / f"{name}.log").open("w"))
        proc = subprocess.Popen([*cmd, *args], stdout=log, stderr=subprocess.STDOUT, env=env)
        procs[name] = proc
        stack.callback(stop_process, proc)

    spawn(
        "service",
        "serve",
        "--port",
        str(http_port),
        "--listen",
        _endpoint(service_z),
        "--store",
        f"sqlite:///{(output / 'skills.db').resolve()}",
        "--workers",
        "1",
    )
    base = f"http://127.0.0.1:{http_port}"
    _service_ready(base, procs)
    # the bridge connects to the service (stored reproductions): start it once the
    # service listens
    spawn(
        "bridge",
        "bridge",
        "--robot",
        "jaco2",
        "--robot-id",
        robot_id,
        "--driver",
        "mock",
        "--listen",
        _endpoint(bridge_z),
        "--connect",
        _endpoint(service_z),
        *(() if record is None else ("--record", str(record.resolve()))),
    )
    spawn(
        "mock-robot",
        "mock-robot",
        "--robot",
        "jaco2",
        "--robot-id",
        robot_id,
        "--listen",
        _endpoint(robot_z),
        "--connect",
        _endpoint(bridge_z),
        "--initial",
        ",".join(f"{v:.12g}" for v in q0),
    )
    session = open_session([_endpoint(me_z)], [_endpoint(bridge_z), _endpoint(service_z)])
    stack.callback(session.close)
    return base, session


def _attach(stack: ExitStack, attach: Attach, procs: dict[str, subprocess.Popen]):
    """A running stack: wait for its service, open a zenoh session to its endpoints (a client
    of its router, in mode auto)."""
    from springline.bridge.zenoh_config import open_session

    base = attach.service_url.rstrip("/")
    _service_ready(base, procs)
    session = open_session([], attach.connect)
    stack.callback(session.close)
    return base, session


def run_demo(
    output: Path,
    *,
    sigma: float,
    speed: float,
    timeout: float,
    attach: Attach | None = None,
    robot_id: str = "jaco2",
    record: Path | None = None,
    quiet: bool = False,
) -> int:
    """Run the demo; 0 when the task ended `done`, 1 otherwise, 2 without the recordings.
    With `record`, the demo's bridge writes its MCAP recording there. Its stages show on a
    terminal's standard error (`progress.Reporter`: silent piped or with `quiet`)."""
    import numpy as np

    from .progress import Reporter

    reporter = Reporter(quiet)

    from springline.engine.examples import DataMissing, recording

    try:
        pushing = recording("jaco_box_pushing.h5")
    except DataMissing as exc:
        typer.echo(f"the demo needs the Jaco2 recording (data/ of the repository): {exc}", err=True)
        return 2
    import h5py

    with h5py.File(pushing, "r") as f:
        recorded = np.asarray(f["cartesian_info/positions"], dtype=float)
        q0 = np.asarray(f["joint_state_info/joint_positions"][0], dtype=float)
    output.mkdir(parents=True, exist_ok=True)
    procs: dict[str, subprocess.Popen] = {}
    with ExitStack() as stack:
        with reporter.step("starting the service, the bridge and the mock robot…"):
            if attach is None:
                base, session = _start_stack(stack, output, procs, q0, robot_id, record)
            else:
                base, session = _attach(stack, attach, procs)
        states: list[dict[str, Any]] = []
        statuses: list[dict[str, Any]] = []
        prefix = f"springline/v1/robots/{robot_id}"
        subs = [
            session.declare_subscriber(
                f"{prefix}/joint_state", lambda s: states.append(json.loads(s.payload.to_bytes()))
            ),
            session.declare_subscriber(
                f"{prefix}/status", lambda s: statuses.append(json.loads(s.payload.to_bytes()))
            ),
        ]
        for sub in subs:
            stack.callback(sub.undeclare)

        def robot_ready() -> bool:
            alive = {
                str(r.ok.key_expr)
                for r in session.liveliness().get("springline/v1/alive/**", timeout=1.0)
                if r.ok is not None
            }
            return {
                f"springline/v1/alive/bridge/{robot_id}",
                f"springline/v1/alive/robot/{robot_id}",
            } <= alive and bool(states)

        with reporter.step("waiting for the bridge and the mock robot…"):
            _wait("the bridge and the mock robot", robot_ready, 60.0, procs)
        typer.echo(f"service on {base}, bridge and mock robot up; storing the skill")
        from springline.client import Client
        from springline.engine.examples import jaco_box_problem

        paper = jaco_box_problem(confidence=sigma)  # 50 nodes, the paper's parameters
        nodes = np.asarray(paper.demonstrations[0].points, dtype=float)
        token = attach.token if attach is not None else None
        with (
            reporter.step("storing the skill, reproducing it on the service…"),
            Client(base, timeout=120.0, token=token) as client,
        ):
            skill = client.create_skill(
                "box-opening",
                [{"points": nodes.tolist()}],
                {"stretch": paper.stretch, "bend": paper.bend, "normalize": paper.normalize},
                description="Kinova Jaco2 opening an electrical box (the paper's experiment)",
            )
            constraints = [c.model_dump(exclude_none=True) for c in paper.constraints]
            stored = client.reproduce_skill(skill.id, {"constraints": constraints})
        overall = stored.result.confidence
        typer.echo(
            f"reproduction {stored.id} stored with skill {skill.id}: p* = "
            f"{stored.result.objective:.4f}, confidence "
            f"{'-' if overall is None else f'{overall:.3f}'}"
        )
        request = {
            "reproduction": {"skill": skill.id, "reproduction_id": stored.id},
            "orientation": "hold",
            "speed_scale": speed,
        }
        replies = list(session.get(f"{prefix}/execute", payload=json.dumps(request), timeout=60.0))
        reply = next((r for r in replies if r.ok is not None or r.err is not None), None)
        if reply is None or reply.ok is None:
            detail = reply.err.payload.to_bytes().decode() if reply is not None else "no reply"
            typer.echo(f"the bridge refused the execution: {detail}", err=True)
            return 1
        plan = json.loads(reply.ok.payload.to_bytes())
        execution = plan["execution"]
        typer.echo(
            f"executing {execution}: {len(plan['joint_path'])} waypoints, {plan['duration']:.1f} s"
        )
        with reporter.bar(execution, 1.0, error="-") as bar:
            final = _follow(statuses, execution, timeout + plan["duration"], procs, bar)
    from .demo_report import DemoRun, summary

    run = DemoRun(
        skill.id, skill.name, sigma, recorded, nodes, stored, plan, states, statuses, final
    )
    centers = np.array([c.center for c in paper.constraints], dtype=float)
    report = _report(output, run, centers)
    for line in summary(report):
        typer.echo(line)
    typer.echo(f"wrote {output / 'report.json'} and {output / 'report.png'}")
    return 0 if final.get("state") == "done" else 1


def _follow(
    statuses: list[dict],
    execution: str,
    timeout: float,
    procs: dict[str, subprocess.Popen],
    bar: Callable[..., None] = lambda *_a, **_k: None,
) -> dict:
    deadline = time.monotonic() + timeout
    last = 0.0
    while time.monotonic() < deadline:
        mine = [s for s in statuses if s.get("execution") == execution]
        if mine and mine[-1]["state"] in ("done", "stopped", "fault"):
            return mine[-1]
        if mine:
            err = mine[-1].get("tracking_error")
            bar(mine[-1].get("progress", 0.0), error="-" if err is None else f"{err * 1e3:.2f} mm")
        if mine and mine[-1].get("progress", 0) - last >= 0.1:
            last = mine[-1]["progress"]
            typer.echo(
                f"  progress {last:.0%}, tracking error "
                f"{1000 * (mine[-1].get('tracking_error') or 0.0):.2f} mm"
            )
        for name, proc in procs.items():
            if proc.poll() is not None:
                return {"state": "fault", "message": f"{name} exited"}
        time.sleep(0.1)
    return {"state": "fault", "message": "timed out"}


def _report(output: Path, run: DemoRun, centers: np.ndarray) -> dict:
    """Write report.json (full precision) and report.png (`plotting.plot_demo`)."""
    import numpy as np

    from springline.bridge.model import RobotModel

    from .demo_report import build_report, write_report
    from .plotting import plot_demo

    report, tool = build_report(run, RobotModel("jaco2"))
    write_report(output, report)
    plot_demo(
        output / "report.png",
        report,
        recorded=run.recorded,
        path=np.asarray(run.stored.result.reproduction, dtype=float),
        tool=tool,
        centers=centers,
        q=np.array([s["position"] for s in run.states], dtype=float),
        t=np.array([s["stamp"] for s in run.states], dtype=float),
    )
    return report
