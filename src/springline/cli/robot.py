"""CLI commands of the robot side: fk, ik, bridge, mock-robot (registered by main.py).

Heavy imports (Pinocchio, Ruckig, zenoh) stay inside the command functions so that
`springline --help` stays fast.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

RobotOpt = Annotated[str, typer.Option("--robot", help="Robot model (jaco2).")]
ListenOpt = Annotated[
    list[str] | None, typer.Option("--listen", help="Zenoh endpoint to listen on (repeatable).")
]
ConnectOpt = Annotated[
    list[str] | None, typer.Option("--connect", help="Zenoh endpoint to connect to (repeatable).")
]
ModeOpt = Annotated[str, typer.Option("--mode", help="Zenoh mode: peer, client or router.")]


def _read_rows(source: str) -> list[list[float]]:
    """JSON rows from FILE or `-` (standard input): a list of rows, or one row."""
    text = sys.stdin.read() if source == "-" else Path(source).read_text()
    data = json.loads(text)
    if isinstance(data, list) and data and all(isinstance(v, int | float) for v in data):
        data = [data]
    if not (isinstance(data, list) and all(isinstance(r, list) for r in data)):
        raise ValueError("expected JSON rows: a list of lists of numbers")
    return data


def _refuse(kind: str, detail: str, loc: list | None = None, code: int = 2) -> None:
    """Print a problem document on standard error and exit with `code`."""
    from springline.schemas.errors import TYPE_BASE, ErrorItem, ProblemDocument

    doc = ProblemDocument(
        type=TYPE_BASE + kind,
        title=kind.replace("-", " ").capitalize(),
        status=422,
        detail=detail,
        errors=[ErrorItem(loc=loc, msg=detail)] if loc is not None else [],
    )
    typer.echo(doc.model_dump_json(exclude_none=True), err=True)
    raise typer.Exit(code)


def fk(
    source: Annotated[str, typer.Argument(help="JSON rows of joint angles (rad), or -.")],
    robot: RobotOpt = "jaco2",
    position_only: Annotated[
        bool, typer.Option("--position-only", help="Rows of x, y, z only.")
    ] = False,
) -> None:
    """Forward kinematics: joint rows in, tool rows out (x, y, z, qx, qy, qz, qw; SI units)."""
    import numpy as np

    from springline.bridge.model import RobotModel, quaternion_xyzw

    try:
        rows = _read_rows(source)
        model = RobotModel(robot)
    except (ValueError, OSError) as exc:
        _refuse("invalid-input", str(exc))
    out = []
    for i, row in enumerate(rows):
        if len(row) != model.nq or not np.all(np.isfinite(row)):
            _refuse("invalid-input", f"row {i}: needs {model.nq} finite joint angles", [i])
        pose = model.fk(np.array(row, dtype=float))
        values = pose.translation.tolist()
        if not position_only:
            values += quaternion_xyzw(pose.rotation).tolist()
        out.append(values)
    typer.echo(json.dumps(out))


def ik(
    source: Annotated[
        str, typer.Argument(help="JSON rows of x, y, z (or x, y, z, qx, qy, qz, qw), or -.")
    ],
    robot: RobotOpt = "jaco2",
    start: Annotated[
        str | None,
        typer.Option("--start", help="Comma-separated start configuration (rad); default rest."),
    ] = None,
) -> None:
    """Inverse kinematics along a path: tool rows in, joint rows out (rad).

    The path is solved waypoint by waypoint, warm-started from the previous solution. An
    unreachable waypoint or a joint jump is refused with its index (exit 2).
    """
    import numpy as np

    from springline.bridge.ik import IKError, solve_path
    from springline.bridge.model import RobotModel, rotation_from_xyzw

    try:
        rows = _read_rows(source)
        model = RobotModel(robot)
        q0 = model.rest if start is None else np.array([float(v) for v in start.split(",")])
    except (ValueError, OSError) as exc:
        _refuse("invalid-input", str(exc))
    if len(q0) != model.nq:
        _refuse("invalid-input", f"--start needs {model.nq} values", ["start"])
    widths = {len(r) for r in rows}
    if not rows or len(widths) != 1 or widths.pop() not in (3, 7):
        _refuse("invalid-input", "rows must all have 3 (position) or 7 (pose) values")
    arr = np.array(rows, dtype=float)
    if not np.all(np.isfinite(arr)):
        _refuse("invalid-input", "rows must be finite")
    rotations = None
    if arr.shape[1] == 7:
        rotations = np.array([rotation_from_xyzw(r[3:]) for r in arr])
    try:
        result = solve_path(model, arr[:, :3], q0, rotations)
    except IKError as exc:
        _refuse("unreachable", str(exc), [exc.index])
    typer.echo(json.dumps(result.joint_path.tolist()))


def bridge(
    robot: RobotOpt = "jaco2",
    driver: Annotated[str, typer.Option("--driver", help="mock or kinova.")] = "mock",
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    mode: ModeOpt = "peer",
    watchdog: Annotated[float, typer.Option(help="Joint state staleness bound (s).")] = 0.1,
    kinova_lib: Annotated[
        str | None,
        typer.Option(
            "--kinova-lib",
            envvar="SPRINGLINE_KINOVA_LIB",
            help="Kinova SDK shared library (USBCommandLayerUbuntu.so).",
        ),
    ] = None,
    state_rate: Annotated[float, typer.Option(help="Kinova joint_state rate (Hz).")] = 100.0,
    following_error: Annotated[
        str | None,
        typer.Option(
            help="Following-error bound (rad): one value, or a comma list of one per joint; "
            "past it the motion stops and faults. Default 0.1."
        ),
    ] = None,
) -> None:
    """Serve springline/v1/robots/<robot>/{execute,plan,cancel} and stream to the arm."""
    import signal
    import threading

    from springline.bridge.model import RobotModel
    from springline.bridge.server import Bridge, BridgeOptions
    from springline.bridge.stream import StreamOptions, favour_process, parse_following_error
    from springline.bridge.zenoh_config import DEFAULT_BRIDGE_LISTEN, open_session

    if driver not in ("mock", "kinova"):
        _refuse("invalid-input", f"--driver must be mock or kinova, got {driver!r}", ["driver"])
    stream = StreamOptions(watchdog=watchdog)
    if following_error is not None:
        try:
            bounds = parse_following_error(following_error, RobotModel(robot).nq)
        except ValueError as exc:
            _refuse("invalid-input", f"--following-error: {exc}", ["following_error"])
        stream = StreamOptions(watchdog=watchdog, following_error=bounds)
    listen = listen if listen is not None else [DEFAULT_BRIDGE_LISTEN]
    favour_process()  # before zenoh starts its threads, so they inherit it
    session = open_session(listen, connect or [], mode)
    try:
        drv = _make_driver(driver, session, robot, kinova_lib, state_rate)
    except Exception as exc:
        session.close()
        _refuse("driver", f"cannot start the {driver} driver: {exc}", code=1)
    server = Bridge(session, robot, drv, BridgeOptions(stream=stream))
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    typer.echo(f"bridge for {robot} ({driver}) on {', '.join(listen) or 'no listener'}", err=True)
    try:
        done.wait()
    finally:
        server.close()
        session.close()


def _make_driver(kind: str, session, robot: str, lib: str | None, state_rate: float):
    """The driver for `kind`: zenoh to a mock robot, or the Kinova SDK through ctypes."""
    from springline.bridge.model import RobotModel

    names = RobotModel(robot).joint_names
    if kind == "mock":
        from springline.bridge.drivers.mock import ZenohDriver

        return ZenohDriver(session, robot, names)
    from springline.bridge.drivers.kinova import KinovaDriver, zenoh_state_publisher

    return KinovaDriver(
        robot,
        names,
        library=lib,
        on_state=zenoh_state_publisher(session, robot),
        state_rate_hz=state_rate,
    )


def mock_robot(
    robot: RobotOpt = "jaco2",
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    mode: ModeOpt = "peer",
    rate: Annotated[float, typer.Option(help="Integration and joint_state rate (Hz).")] = 100.0,
    command_timeout: Annotated[
        float, typer.Option(help="Stop when no command arrived for this long (s).")
    ] = 0.05,
    initial: Annotated[
        str | None, typer.Option(help="Comma-separated start configuration (rad); default rest.")
    ] = None,
    freeze_after: Annotated[
        float | None,
        typer.Option(help="Fault: stop moving this long (s) after an execution's first command."),
    ] = None,
    freeze_for: Annotated[
        float | None,
        typer.Option(help="Fault: how long the freeze lasts (s); default the whole execution."),
    ] = None,
    lag: Annotated[float, typer.Option(help="Fault: motion follows commands this late (s).")] = 0.0,
    drop_rate: Annotated[
        float, typer.Option(help="Fault: fraction of commands ignored, at random (0..1).")
    ] = 0.0,
    seed: Annotated[int | None, typer.Option(help="Seed of --drop-rate's choices.")] = None,
) -> None:
    """Run a mock robot: integrate joint commands under the limits, publish joint_state.

    The fault options (freeze, lag, dropped commands) exercise the bridge's supervision.
    """
    from springline.bridge.mock_robot import MockOptions, serve
    from springline.bridge.stream import favour_process
    from springline.bridge.zenoh_config import DEFAULT_BRIDGE_LISTEN, open_session

    try:
        q0 = None if initial is None else tuple(float(v) for v in initial.split(","))
        options = MockOptions(
            rate,
            command_timeout,
            q0,
            freeze_after=freeze_after,
            freeze_for=freeze_for,
            lag=lag,
            drop_rate=drop_rate,
            seed=seed,
        )
    except ValueError as exc:
        _refuse("invalid-input", str(exc))
    connect = connect if connect is not None else [DEFAULT_BRIDGE_LISTEN]
    favour_process()  # before zenoh starts its threads, so they inherit it
    session = open_session(listen or [], connect, mode)
    try:
        serve(session, robot, options)
    finally:
        session.close()


def register(app: typer.Typer) -> None:
    """Add this module's commands to `app`."""
    app.command("fk")(fk)
    app.command("ik")(ik)
    app.command("bridge")(bridge)
    app.command("mock-robot")(mock_robot)
