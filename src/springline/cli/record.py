"""`springline record`: write a robot's joint_state, joint_command, status, plans and refusals
to an MCAP file with ROS 2 schemas (springline.recording), until Ctrl-C, SIGTERM or --duration.

Heavy imports (zenoh, mcap) stay inside the command so that `springline --help` stays fast.
Registered by main.py.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def record(
    out: Annotated[
        Path,
        typer.Option(
            "--out", "-o", help="A .mcap file, or a folder (a new file named by robot and time)."
        ),
    ],
    robot: Annotated[str, typer.Option("--robot", help="Robot key to record.")] = "jaco2",
    connect: Annotated[
        list[str] | None,
        typer.Option("--connect", help="Zenoh endpoint to connect to (repeatable)."),
    ] = None,
    listen: Annotated[
        list[str] | None, typer.Option("--listen", help="Zenoh endpoint to listen on (repeatable).")
    ] = None,
    mode: Annotated[
        str,
        typer.Option(
            "--mode",
            help="Zenoh mode: auto (a client of one --connect endpoint, the bridge or a router, "
            "and no --listen; else a peer), peer or client.",
        ),
    ] = "auto",
    duration: Annotated[
        float | None, typer.Option("--duration", min=0.0, help="Stop after this long (s).")
    ] = None,
) -> None:
    """Record a robot's messages into MCAP (ROS 2 types: ros2 bag, Foxglove, rosbags read it).

    Prints the file name and the count of messages written per topic as JSON on standard
    output when it stops.
    """
    import signal
    import threading

    from springline.bridge.zenoh_config import DEFAULT_BRIDGE_LISTEN, open_session
    from springline.recording.recorder import Recorder, default_path
    from springline.schemas.topology import MODES

    if mode not in MODES:
        typer.echo(f"--mode must be auto, peer or client, got {mode!r}", err=True)
        raise typer.Exit(2)
    path = out if out.suffix == ".mcap" else default_path(out, robot)
    if listen is None and connect is None:
        connect = [DEFAULT_BRIDGE_LISTEN]
    try:
        session = open_session(listen or [], connect or [], mode)
    except Exception as exc:  # a malformed endpoint, mostly
        typer.echo(f"cannot open the zenoh session: {exc}", err=True)
        raise typer.Exit(2) from None
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    try:
        recorder = Recorder(session, robot, path)
    except OSError as exc:
        session.close()
        typer.echo(f"cannot write {path}: {exc.strerror}", err=True)
        raise typer.Exit(2) from None
    typer.echo(f"recording {robot} into {path}", err=True)
    try:
        done.wait(duration)
    finally:
        summary = recorder.close()
        session.close()
    typer.echo(json.dumps(summary))


def register(app: typer.Typer) -> None:
    """Add `record` to `app`."""
    app.command("record")(record)
