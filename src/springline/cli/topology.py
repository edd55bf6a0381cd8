"""CLI commands of the zenoh topology: `router` (a router session) and `alive` (who is up).

`springline router` runs the stack's zenoh router without Docker: a Python session in router
mode opened with a JSON5 file (the one in docker/zenoh/ for the compose stack) or the embedded
default (loopback, multicast scouting off). `springline alive` lists the liveliness tokens of
the Springline processes on the network; with `--expect` it is a healthcheck.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

DEFAULT_ROUTER_LISTEN = "tcp/127.0.0.1:7447"
EMBEDDED_ROUTER_CONFIG: dict[str, object] = {
    "mode": "router",
    "listen/endpoints": [DEFAULT_ROUTER_LISTEN],
    "connect/endpoints": [],
    "scouting/multicast/enabled": False,
    "scouting/gossip/enabled": True,
    "transport/link/tx/lease": 1000,
}
"""The router without a file: loopback only, gossip on (zenoh's default), a 1 s lease."""

EXIT_CONFIG = 2
"""The router's configuration is unreadable, not a router's, or its endpoints cannot be opened."""
EXIT_MISSING = 1
"""`alive --expect`: a process expected alive is not."""


def register(app: typer.Typer) -> None:
    """Add `router` and `alive` to `app`."""
    app.command()(router)
    app.command()(alive)


def router_config(config: Path | None, listen: list[str] | None):
    """The router's zenoh.Config: the file's (its mode must be router) or the embedded one,
    with `listen` (when given) over its endpoints."""
    import zenoh

    if config is None:
        cfg = zenoh.Config()
        for key, value in EMBEDDED_ROUTER_CONFIG.items():
            cfg.insert_json5(key, json.dumps(value))
    else:
        cfg = zenoh.Config.from_file(str(config))
        mode = json.loads(cfg.get_json("mode"))
        if mode != "router":
            raise ValueError(f'{config} is a {mode or "peer"}\'s configuration: set mode: "router"')
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(listen))
    return cfg


def router(
    config: Annotated[
        Path | None,
        typer.Option(
            "--config",
            help="zenoh JSON5 router configuration (e.g. docker/zenoh/router.json5); "
            f"default: embedded, listening on {DEFAULT_ROUTER_LISTEN}.",
        ),
    ] = None,
    listen: Annotated[
        list[str] | None,
        typer.Option("--listen", help="Endpoint to listen on, over the config's (repeatable)."),
    ] = None,
) -> None:
    """Run a zenoh router until SIGTERM or Ctrl-C: every Springline process connects to it in
    client mode (`--connect ENDPOINT`, mode auto or client), whatever its gossip setting."""
    import signal
    import threading

    import zenoh

    try:
        cfg = router_config(config, listen)
        session = zenoh.open(cfg)
    except (ValueError, OSError, zenoh.ZError) as exc:
        typer.echo(f"springline router: cannot start the router: {exc}", err=True)
        raise typer.Exit(EXIT_CONFIG) from None
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    endpoints = json.loads(cfg.get_json("listen/endpoints"))
    where = ", ".join(endpoints) if isinstance(endpoints, list) else str(endpoints)
    typer.echo(f"zenoh router {session.info.zid()} on {where}", err=True)
    try:
        done.wait()
    finally:
        session.close()


def alive(
    connect: Annotated[
        list[str],
        typer.Option("--connect", help="Zenoh endpoint: a router, or a listening peer."),
    ],
    expect: Annotated[
        list[str] | None,
        typer.Option(
            "--expect",
            help="ROLE/NAME that must be alive (service/<instance>, bridge/<robot-id>, "
            "robot/<robot-id>; * matches any name); repeatable. Exit 1 when one is missing.",
        ),
    ] = None,
    mode: Annotated[
        str, typer.Option("--mode", help="Zenoh mode: auto (client to one endpoint), client.")
    ] = "auto",
    timeout: Annotated[float, typer.Option(help="Seconds to wait for the tokens.")] = 3.0,
) -> None:
    """List the live Springline processes (their liveliness tokens), one ROLE/NAME a line."""
    import fnmatch
    import time

    from springline.bridge.zenoh_config import open_session

    try:
        session = open_session([], connect, mode, connect_timeout=timeout)
    except Exception as exc:  # a TopologyError, a bad endpoint, nothing listening there
        typer.echo(f"springline alive: cannot open the zenoh session: {exc}", err=True)
        raise typer.Exit(EXIT_CONFIG) from None
    wanted = list(expect or [])
    deadline = time.monotonic() + timeout
    try:
        while True:
            found = sorted(
                str(r.ok.key_expr).removeprefix("springline/v1/alive/")
                for r in session.liveliness().get("springline/v1/alive/**", timeout=1.0)
                if r.ok is not None
            )
            missing = [w for w in wanted if not fnmatch.filter(found, w)]
            if not missing or time.monotonic() >= deadline:
                break
            time.sleep(0.2)
    finally:
        session.close()
    for name in found:
        typer.echo(name)
    if missing:
        typer.echo(f"springline alive: not alive: {', '.join(missing)}", err=True)
        raise typer.Exit(EXIT_MISSING)
