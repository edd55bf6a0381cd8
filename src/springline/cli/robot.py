"""CLI commands of the robot side: fk, ik, robot, plan, execute, bridge, mock-robot.

Heavy imports (Pinocchio, Ruckig, zenoh, rich) stay inside the command functions so that
`springline --help` stays fast. Registered by main.py.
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
RobotIdOpt = Annotated[
    str | None,
    typer.Option(
        "--robot-id",
        help="Name of this arm on the network (its keys springline/v1/robots/<id>/...); "
        "default: the model's name. Two arms of one model need two ids.",
    ),
]
RequestArg = Annotated[
    str, typer.Argument(help="JSON ExecuteRequest file, or - for standard input.")
]

EXIT_INVALID = 2
"""Invalid input: the request does not validate (or the bridge says so)."""
EXIT_REFUSED_PLAN = 3
"""The plan is refused: unreachable node, joint jump, limits, path tolerance, ..."""
EXIT_FAULT = 5
"""The execution ended in `fault` (watchdog, robot gone, following error, ...)."""
EXIT_STOPPED = 6
"""The execution ended in `stopped`: cancelled (Ctrl-C, or anyone's cancel) or emergency stop."""
EXIT_NO_BRIDGE = 7
"""No bridge answered within --timeout, or it went away (or fell silent) during the execution."""
EXIT_NOT_NOW = 8
"""The bridge refused to move now: busy, emergency stop latched, no robot, not found."""
EXIT_ABANDONED = 130
"""Ctrl-C before the request was sent, or a second one: stopped waiting (the cancel is sent)."""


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
    from springline.schemas.errors import problem_document

    doc = problem_document(kind, detail, loc)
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


def _problem(doc, code: int) -> None:
    """Print a ProblemDocument on standard error and exit with `code`."""
    typer.echo(doc.model_dump_json(exclude_none=True), err=True)
    raise typer.Exit(code)


def _read_request(source: str):
    """The ExecuteRequest in FILE or `-`; an unreadable or invalid one exits 2 (problem)."""
    from pydantic import ValidationError

    from springline.schemas.errors import validation_problem
    from springline.schemas.robot import ExecuteRequest

    try:
        payload = sys.stdin.buffer.read() if source == "-" else Path(source).read_bytes()
    except OSError as exc:
        _refuse("invalid-input", f"cannot read {source}: {exc.strerror}", ["file"])
    try:
        return ExecuteRequest.model_validate_json(payload)
    except ValidationError as exc:
        _problem(validation_problem(exc), EXIT_INVALID)


def _model(robot: str):
    """The RobotModel of `robot`; an unknown name exits 2 with a problem naming `robot`."""
    from springline.bridge.model import RobotModel

    try:
        return RobotModel(robot)
    except ValueError as exc:
        _refuse("invalid-input", str(exc), ["robot"])


def robot_info(robot: RobotOpt = "jaco2") -> None:
    """The robot model as JSON: joint names, tool frame, joint limits (SI), rest posture."""
    model = _model(robot)
    lim = model.limits
    info = {
        "name": model.name,
        "joint_names": model.joint_names,
        "tool_frame": model.tool_frame,
        "limits": {
            "lower": lim.lower.tolist(),
            "upper": lim.upper.tolist(),
            "velocity": lim.velocity.tolist(),
            "acceleration": lim.acceleration.tolist(),
            "jerk": lim.jerk.tolist(),
        },
        "rest": model.rest.tolist(),
    }
    typer.echo(json.dumps(info))


def plan(source: RequestArg, robot: RobotOpt = "jaco2") -> None:
    """Plan an ExecuteRequest offline (no robot, no bridge) and print the Plan as JSON.

    Plans from the request's `initial_position`, else the rest posture, exactly as the bridge
    would. Exit 2: invalid input (or a stored-reproduction reference, which needs a bridge and
    a service: use `springline execute --dry-run`); 3: the plan is refused (unreachable node,
    joint jump, limits, ...), the problem document naming the node.
    """
    import os

    import numpy as np

    from springline.bridge.planner import PLANNING_TITLES, PlanningError, plan_execution
    from springline.schemas.errors import problem_document

    request = _read_request(source)
    model = _model(robot)
    if not isinstance(request.reproduction, list):
        _refuse(
            "invalid-input",
            "a stored reproduction cannot be planned offline: use `springline execute "
            "--dry-run` against a running bridge (it asks the service for the path)",
            ["reproduction"],
        )
    q0 = model.rest
    if request.initial_position is not None:
        q0 = np.array(request.initial_position, dtype=float)
        if len(q0) != model.nq:
            _refuse("invalid-input", f"needs {model.nq} joint values", ["initial_position"])
    points = np.array(request.reproduction, dtype=float)
    try:
        planned = plan_execution(model, request, points, q0, f"offline-{os.getpid():x}")
    except PlanningError as exc:
        loc = ["reproduction", exc.node] if exc.node is not None else None
        doc = problem_document(exc.kind, exc.detail, loc, title=PLANNING_TITLES.get(exc.kind))
        _problem(doc, EXIT_REFUSED_PLAN)
    typer.echo(planned.plan.model_dump_json())


def _refusal_code(doc: dict) -> int:
    """Exit code of a bridge refusal: 2 invalid input, 3 refused plan (any other 422),
    8 not now (busy, estop, no-robot, not-found, no-service), 1 anything else (internal)."""
    kind = str(doc.get("type", "")).rsplit("/", 1)[-1]
    status = doc.get("status")
    if kind == "invalid-input" or status in (400, 413):
        return EXIT_INVALID
    if status == 422:
        return EXIT_REFUSED_PLAN
    if status in (404, 409, 503):
        return EXIT_NOT_NOW
    return 1


def _summary(plan) -> str:
    """One human line about a Plan: execution, nodes, duration, residual, speed, planning."""
    return (
        f"{plan.execution}: {len(plan.joint_path)} nodes, {plan.duration:.2f} s, max IK residual "
        f"{plan.max_ik_residual * 1e3:.3f} mm, max path deviation "
        f"{plan.max_path_deviation * 1e3:.3f} mm, peak velocity "
        f"{plan.peak_velocity_ratio:.0%} of the limit, planned in {plan.planning_ms:.0f} ms"
        + (" (dry run)" if plan.dry_run else "")
    )


def execute(
    source: RequestArg,
    connect: Annotated[
        list[str] | None,
        typer.Option("--connect", help="Zenoh endpoint of the bridge (repeatable)."),
    ] = None,
    robot: RobotOpt = "jaco2",
    robot_id: RobotIdOpt = None,
    mode: Annotated[
        str,
        typer.Option(
            "--mode", help="Zenoh mode: auto (client, as it only connects), peer or client."
        ),
    ] = "auto",
    timeout: Annotated[
        float,
        typer.Option(
            "--timeout",
            help="Seconds to wait for the bridge to answer, and the longest status silence "
            "allowed during the execution.",
        ),
    ] = 10.0,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Plan on the bridge, move nothing; print the Plan.")
    ] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No plan summary, no progress bar.")
    ] = False,
) -> None:
    """Execute a tool path through a running bridge; print the final status.

    Sends the ExecuteRequest to springline/v1/robots/<robot-id>/execute, prints
    the Plan summary on standard error, follows .../status with a progress bar
    (only when standard output is a terminal, and not with --quiet) and prints
    the final Status as JSON on standard output. Ctrl-C cancels the execution
    (a controlled stop) and waits for its final status; a second Ctrl-C stops
    waiting. With --dry-run the bridge only plans: the Plan is printed.

    Exit codes:
    0 done (or a dry run planned);
    1 any other refusal (the bridge's internal error);
    2 invalid input;
    3 plan refused (the bridge's problem document on standard error);
    5 fault;
    6 stopped (cancelled, or emergency stop);
    7 no bridge answered within --timeout, or it went away;
    8 the bridge refused to move now (busy, estop, no robot, not found);
    130 Ctrl-C before the request was sent, or a second Ctrl-C.
    """
    from springline.bridge.zenoh_config import DEFAULT_BRIDGE_LISTEN, TopologyError, open_session

    request = _read_request(source)
    if dry_run:
        request = request.model_copy(update={"dry_run": True})
    if mode not in ("auto", "peer", "client"):
        _refuse("invalid-input", f"--mode must be auto, peer or client, got {mode!r}", ["mode"])
    if not timeout > 0:
        _refuse("invalid-input", "--timeout must be positive", ["timeout"])
    endpoints = connect or [DEFAULT_BRIDGE_LISTEN]
    try:
        session = open_session([], endpoints, mode, connect_timeout=timeout)
    except TopologyError as exc:
        _refuse("invalid-input", f"cannot open the zenoh session: {exc}", [exc.field])
    except Exception as exc:  # a malformed endpoint, or (a client) nothing listening there
        if "Unable to connect" in str(exc):
            detail = f"nothing answered on {', '.join(endpoints)} within {timeout:g} s"
            raise typer.Exit(_Follower.no_bridge(detail)) from None
        _refuse("invalid-input", f"cannot open a zenoh session to {endpoints}: {exc}", ["connect"])
    try:
        code = _Follower(session, robot_id or robot, request, timeout, quiet, endpoints).run()
    finally:
        session.close()
    raise typer.Exit(code)


class _Follower:
    """One `execute`: query the bridge, follow the execution's status, cancel on Ctrl-C.

    Zenoh callbacks only put events on a queue; the main thread does everything else, so a
    SIGINT (which Python delivers to the main thread) is handled between two queue polls.
    """

    POLL = 0.1  # s between checks for Ctrl-C and status silence

    def __init__(self, session, robot: str, request, timeout: float, quiet: bool, endpoints):
        import queue

        self.session = session
        self.robot = robot
        self.request = request
        self.timeout = timeout
        self.quiet = quiet
        self.endpoints = endpoints
        self.events: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self.interrupts = 0

    def _no_bridge(self, detail: str) -> int:
        """Report on standard error that no bridge answered; the exit code to use."""
        return self.no_bridge(detail)

    @staticmethod
    def no_bridge(detail: str) -> int:
        """Report on standard error that no bridge answered; the exit code to use."""
        from springline.schemas.errors import problem_document

        doc = problem_document("no-bridge", detail, status=503)
        typer.echo(doc.model_dump_json(exclude_none=True), err=True)
        return EXIT_NO_BRIDGE

    def _say(self, text: str) -> None:
        if not self.quiet:
            typer.echo(text, err=True)

    def run(self) -> int:
        """Everything, with Ctrl-C caught as a counter; returns the exit code."""
        import signal

        previous = signal.signal(signal.SIGINT, self._on_sigint)
        try:
            return self._run()
        finally:
            signal.signal(signal.SIGINT, previous)

    def _on_sigint(self, *_: object) -> None:
        self.interrupts += 1
        if self.interrupts > 1:
            raise typer.Exit(EXIT_ABANDONED)

    def _run(self) -> int:
        from springline.bridge.keys import EXECUTE, STATUS, alive_key, robot_key
        from springline.schemas.robot import Plan

        subs = [
            self.session.declare_subscriber(
                robot_key(self.robot, STATUS),
                lambda s: self.events.put(("status", s.payload.to_bytes())),
            ),
            self.session.liveliness().declare_subscriber(
                alive_key("bridge", self.robot), self._on_alive
            ),
        ]
        try:
            if not self._wait_for_bridge(alive_key("bridge", self.robot)):
                if self.interrupts:
                    return EXIT_ABANDONED
                return self._no_bridge(
                    f"no {self.robot} bridge on {', '.join(self.endpoints)} within {self.timeout} s"
                )
            reply = self._query(EXECUTE, self.request.model_dump_json())
            if reply is None:
                return self._no_bridge(f"the {self.robot} bridge did not answer execute")
            ok, body = reply
            if not ok:
                typer.echo(body.decode(errors="replace"), err=True)
                try:
                    doc = json.loads(body)
                except ValueError:
                    doc = {}
                return _refusal_code(doc if isinstance(doc, dict) else {})
            plan = Plan.model_validate_json(body)
            self._say(_summary(plan))
            if plan.dry_run:
                typer.echo(plan.model_dump_json())
                return 0
            return self._follow(plan.execution)
        finally:
            for sub in subs:
                sub.undeclare()

    def _on_alive(self, sample) -> None:
        """Liveliness of the bridge: its token going away ends the wait (exit 7)."""
        import zenoh

        if sample.kind == zenoh.SampleKind.DELETE:
            self.events.put(("gone", b""))

    def _wait_for_bridge(self, token: str) -> bool:
        """Poll the bridge's liveliness token until it shows, --timeout passes or Ctrl-C."""
        import time

        deadline = time.monotonic() + self.timeout
        while not self.interrupts:
            left = deadline - time.monotonic()
            replies = self.session.liveliness().get(token, timeout=max(min(0.5, left), 0.05))
            if any(r.ok is not None for r in replies):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)
        return False

    def _query(self, name: str, payload: str) -> tuple[bool, bytes] | None:
        """Query .../<name> of the robot: (True, reply) or (False, problem); None: no reply."""
        from springline.bridge.keys import robot_key

        for reply in self.session.get(
            robot_key(self.robot, name), payload=payload, timeout=self.timeout
        ):
            if reply.ok is not None:
                return True, reply.ok.payload.to_bytes()
            return False, reply.err.payload.to_bytes()
        return None

    def _progress(self):
        """A rich progress bar on standard output, or None (not a terminal, or --quiet)."""
        if self.quiet or not sys.stdout.isatty():
            return None
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            Progress,
            TaskProgressColumn,
            TextColumn,
            TimeElapsedColumn,
        )

        return Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TaskProgressColumn(),
            TextColumn("tracking error {task.fields[error]}"),
            TimeElapsedColumn(),
            console=Console(file=sys.stdout),
        )

    def _follow(self, execution: str) -> int:
        """Follow the status of `execution` to its end; print it; the exit code of its state."""
        import contextlib
        import queue
        import time

        from pydantic import ValidationError

        from springline.bridge.keys import CANCEL
        from springline.schemas.robot import Status

        bar = self._progress()
        final: Status | None = None
        cancel_sent = False
        last = time.monotonic()
        with bar if bar is not None else contextlib.nullcontext():
            task = bar.add_task(execution, total=1.0, error="-") if bar is not None else None
            while final is None:
                if self.interrupts and not cancel_sent:
                    cancel_sent = True
                    self._say(f"cancelling {execution} (Ctrl-C again to stop waiting)")
                    if self._query(CANCEL, json.dumps({"execution": execution})) is None:
                        self._say("the bridge did not answer the cancel query")
                    last = time.monotonic()
                try:
                    kind, body = self.events.get(timeout=self.POLL)
                except queue.Empty:
                    if time.monotonic() - last > self.timeout:
                        return self._no_bridge(
                            f"no status of {execution} for {self.timeout} s; the bridge is silent"
                        )
                    continue
                if kind == "gone":
                    return self._no_bridge(f"the {self.robot} bridge went away during {execution}")
                try:
                    status = Status.model_validate_json(body)
                except ValidationError:
                    continue
                if status.execution != execution:
                    continue
                last = time.monotonic()
                if bar is not None and task is not None:
                    err = status.tracking_error
                    bar.update(
                        task,
                        completed=status.progress,
                        description=f"{execution} {status.state}",
                        error="-" if err is None else f"{err * 1e3:.2f} mm",
                    )
                if status.state in ("done", "stopped", "fault"):
                    final = status
        typer.echo(final.model_dump_json())
        if final.state != "done" or final.message:
            self._say(
                f"{execution} {final.state}" + (f": {final.message}" if final.message else "")
            )
        return {"done": 0, "stopped": EXIT_STOPPED}.get(final.state, EXIT_FAULT)


ZenohConfigOpt = Annotated[
    Path | None,
    typer.Option(
        "--zenoh-config",
        help="Zenoh JSON5 config file (TLS, access control); --mode, --listen and --connect "
        "given explicitly override its values.",
    ),
]
ResetKeyOnlyOpt = Annotated[
    bool,
    typer.Option(
        "--estop-reset-key-only",
        help='Take estop resets only on .../estop/reset (refuse {"reset": true} on .../estop): '
        "with an access-control policy that keeps that key to operators (docs/security.md).",
    ),
]
FileModeOpt = Annotated[
    str | None,
    typer.Option(
        "--mode",
        help="Zenoh mode: auto, peer, client or router (default auto: a client when one "
        "--connect is given and no --listen, else a peer; with --zenoh-config, the file's).",
    ),
]


def bridge(
    robot: RobotOpt = "jaco2",
    robot_id: RobotIdOpt = None,
    driver: Annotated[str, typer.Option("--driver", help="mock or kinova.")] = "mock",
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    mode: FileModeOpt = None,
    zenoh_config: ZenohConfigOpt = None,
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
    kinova_serial: Annotated[
        str | None,
        typer.Option(
            "--kinova-serial",
            envvar="SPRINGLINE_KINOVA_SERIAL",
            help="Serial number of the Kinova arm to drive (needed when several are plugged in).",
        ),
    ] = None,
    following_error: Annotated[
        str | None,
        typer.Option(
            help="Following-error bound (rad): one value, or a comma list of one per joint; "
            "past it the motion stops and faults. Default 0.1."
        ),
    ] = None,
    max_nodes: Annotated[
        int, typer.Option(min=1, help="Longest path planned (nodes); longer: 413 too-large.")
    ] = 20_000,
    plan_timeout: Annotated[
        float,
        typer.Option(min=0.01, help="Planning time limit (s); longer: 503 plan-timeout."),
    ] = 10.0,
    estop_reset_key_only: ResetKeyOnlyOpt = False,
    record: Annotated[
        Path | None,
        typer.Option(
            "--record",
            help="Record joint_state, joint_command, status and plans into a new MCAP file "
            "(ROS 2 types) in this folder, written from a queue on its own thread.",
        ),
    ] = None,
) -> None:
    """Serve springline/v1/robots/<robot-id>/{execute,plan,cancel} and stream to the arm."""
    import os
    import signal
    import threading

    if kinova_serial:  # the Kinova driver reads it from there
        os.environ["SPRINGLINE_KINOVA_SERIAL"] = kinova_serial

    from springline.bridge.model import RobotModel
    from springline.bridge.server import Bridge, BridgeOptions
    from springline.bridge.stream import StreamOptions, favour_process, parse_following_error
    from springline.bridge.zenoh_config import DEFAULT_BRIDGE_LISTEN, default_listen

    if driver not in ("mock", "kinova"):
        _refuse("invalid-input", f"--driver must be mock or kinova, got {driver!r}", ["driver"])
    stream = StreamOptions(watchdog=watchdog)
    if following_error is not None:
        try:
            bounds = parse_following_error(following_error, RobotModel(robot).nq)
        except ValueError as exc:
            _refuse("invalid-input", f"--following-error: {exc}", ["following_error"])
        stream = StreamOptions(watchdog=watchdog, following_error=bounds)
    if listen is None and zenoh_config is None and default_listen(mode, connect):
        listen = [DEFAULT_BRIDGE_LISTEN]
    name = robot_id or robot
    favour_process()  # before zenoh starts its threads, so they inherit it
    session = _open_robot_session(listen, connect, mode, zenoh_config)
    recorder = None
    if record is not None:  # before the bridge, so its first status is in the file
        from springline.recording.recorder import Recorder, default_path

        recorder = Recorder(session, name, default_path(record, name))
    try:
        drv = _make_driver(driver, session, robot, kinova_lib, state_rate, name)
    except Exception as exc:
        if recorder is not None:
            recorder.close()
        session.close()
        _refuse("driver", f"cannot start the {driver} driver: {exc}", code=1)
    options = BridgeOptions(
        stream=stream,
        max_nodes=max_nodes,
        plan_timeout=plan_timeout,
        estop_reset_key_only=estop_reset_key_only,
    )
    server = Bridge(session, robot, drv, options, robot_id=name)
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    if zenoh_config is not None:
        where = f"the endpoints of {zenoh_config}"
    else:
        where = ", ".join([*(listen or []), *(f"-> {e}" for e in connect or [])])
    typer.echo(f"bridge for {name} ({robot}, {driver}) on {where or 'no endpoint'}", err=True)
    try:
        done.wait()
    finally:
        server.close()
        if recorder is not None:
            typer.echo(json.dumps(recorder.close()), err=True)
        session.close()


def _open_robot_session(
    listen: list[str] | None, connect: list[str] | None, mode: str | None, config: Path | None
):
    """The bridge's or mock robot's zenoh session; a bad config file or mode exits 2."""
    from springline.bridge.zenoh_config import TopologyError, open_session

    try:
        return open_session(listen, connect, mode, config)
    except TopologyError as exc:
        _refuse("invalid-input", f"cannot open the zenoh session: {exc}", [exc.field])
    except Exception as exc:  # zenoh reports a bad file as ZError
        where = "zenoh_config" if config is not None else "mode"
        _refuse("invalid-input", f"cannot open the zenoh session: {exc}", [where])


def _make_driver(kind: str, session, robot: str, lib: str | None, state_rate: float, robot_id: str):
    """The driver for `kind`: zenoh to a mock robot, or the Kinova SDK through ctypes; its
    keys are `robot_id`'s, its joints the `robot` model's."""
    from springline.bridge.model import RobotModel

    names = RobotModel(robot).joint_names
    if kind == "mock":
        from springline.bridge.drivers.mock import ZenohDriver

        return ZenohDriver(session, robot_id, names)
    from springline.bridge.drivers.kinova import KinovaDriver, zenoh_state_publisher

    return KinovaDriver(
        robot_id,
        names,
        library=lib,
        on_state=zenoh_state_publisher(session, robot_id),
        state_rate_hz=state_rate,
    )


def mock_robot(
    robot: RobotOpt = "jaco2",
    robot_id: RobotIdOpt = None,
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    mode: FileModeOpt = None,
    zenoh_config: ZenohConfigOpt = None,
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
    estop_reset_key_only: ResetKeyOnlyOpt = False,
) -> None:
    """Run a mock robot: integrate joint commands under the limits, publish joint_state.

    The fault options (freeze, lag, dropped commands) exercise the bridge's supervision.
    """
    from springline.bridge.mock_robot import MockOptions, serve
    from springline.bridge.stream import favour_process
    from springline.bridge.zenoh_config import DEFAULT_BRIDGE_LISTEN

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
            estop_reset_key_only=estop_reset_key_only,
        )
    except ValueError as exc:
        _refuse("invalid-input", str(exc))
    if connect is None and zenoh_config is None:
        connect = [DEFAULT_BRIDGE_LISTEN]
    favour_process()  # before zenoh starts its threads, so they inherit it
    session = _open_robot_session(listen, connect, mode, zenoh_config)
    try:
        serve(session, robot, options, robot_id=robot_id)
    finally:
        session.close()


def register(app: typer.Typer) -> None:
    """Add this module's commands to `app`."""
    app.command("fk")(fk)
    app.command("ik")(ik)
    app.command("robot")(robot_info)
    app.command("plan")(plan)
    app.command("execute")(execute)
    app.command("bridge")(bridge)
    app.command("mock-robot")(mock_robot)
