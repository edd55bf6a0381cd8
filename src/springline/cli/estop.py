"""`springline estop`: latch or reset a robot's emergency stop, and say what the bridge made of it.

Latching puts on `springline/v1/robots/<robot>/estop`; `--reset` puts on `.../estop/reset`,
the key an access-control policy keeps to operators (docs/security.md). The command then waits
for the bridge's status that answers it. Registered by main.py.
"""

from __future__ import annotations

import contextlib
import json
import queue
import time
from typing import Annotated

import typer

from .robot import (
    EXIT_INVALID,
    EXIT_NO_BRIDGE,
    EXIT_NOT_NOW,
    ConnectOpt,
    FileModeOpt,
    RobotIdOpt,
    RobotOpt,
    ZenohConfigOpt,
    _open_robot_session,
    _refuse,
)


def estop(
    reset: Annotated[
        bool, typer.Option("--reset", help="Clear the latched stop instead of latching it.")
    ] = False,
    robot: RobotOpt = "jaco2",
    robot_id: RobotIdOpt = None,
    connect: ConnectOpt = None,
    mode: FileModeOpt = None,
    zenoh_config: ZenohConfigOpt = None,
    source: Annotated[
        str, typer.Option("--source", help="Who stops the arm (in the latch message).")
    ] = "operator",
    timeout: Annotated[
        float, typer.Option("--timeout", help="Seconds to wait for the bridge's status.")
    ] = 5.0,
) -> None:
    """Latch (or with --reset clear) a robot's emergency stop; print the bridge's status.

    Exit codes: 0 the bridge confirmed; 8 the reset was refused (an execution still runs, the
    arm still moves, or the bridge takes resets only on estop/reset); 7 no bridge status within
    --timeout (the stop may still have reached the robot: check it); 2 invalid input.
    """
    from springline.bridge.keys import ESTOP, ESTOP_RESET, STATUS, robot_key
    from springline.bridge.zenoh_config import DEFAULT_BRIDGE_LISTEN
    from springline.schemas.robot import Status

    robot = robot_id or robot  # the keys are the arm's name
    if not timeout > 0:
        _refuse("invalid-input", "--timeout must be positive", ["timeout"], EXIT_INVALID)
    if connect is None and zenoh_config is None:
        connect = [DEFAULT_BRIDGE_LISTEN]
    session = _open_robot_session([] if zenoh_config is None else None, connect, mode, zenoh_config)
    statuses: queue.SimpleQueue[Status] = queue.SimpleQueue()

    def on_status(sample) -> None:
        with contextlib.suppress(ValueError):  # not a status: not an answer
            statuses.put(Status.model_validate_json(sample.payload.to_bytes()))

    try:
        sub = session.declare_subscriber(robot_key(robot, STATUS), on_status)
        time.sleep(0.2)  # let the subscription reach the bridge before the sample
        sent = time.time()
        if reset:
            session.put(robot_key(robot, ESTOP_RESET), json.dumps({"source": source}))
        else:
            session.put(robot_key(robot, ESTOP), json.dumps({"source": source}))
        answer = _answer(statuses, sent, reset, timeout)
        sub.undeclare()
    finally:
        session.close()
    if answer is None:
        typer.echo(f"no status from the {robot} bridge within {timeout:g} s", err=True)
        raise typer.Exit(EXIT_NO_BRIDGE)
    typer.echo(answer.model_dump_json())
    raise typer.Exit(EXIT_NOT_NOW if reset and answer.estop else 0)


def _answer(statuses: queue.SimpleQueue, sent: float, reset: bool, timeout: float):
    """The first status stamped after `sent` that answers a latch (estop on) or a reset."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        try:
            status = statuses.get(timeout=left)
        except queue.Empty:
            return None
        if status.stamp < sent - 1e-3:
            continue
        if not reset and status.estop:
            return status
        if reset and "reset" in status.message:
            return status
    return None


def register(app: typer.Typer) -> None:
    """Add `estop` to the CLI."""
    app.command("estop")(estop)
