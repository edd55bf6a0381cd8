"""CLI commands: serve (registered on the root app by main.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    """Add this module's commands to `app`."""
    app.command()(serve)


def serve(
    host: Annotated[
        str | None, typer.Option(help="HTTP bind address (default: 127.0.0.1).")
    ] = None,
    port: Annotated[int | None, typer.Option(help="HTTP port (default: 8700).")] = None,
    workers: Annotated[
        int | None, typer.Option(help="Solver processes (default: every core).")
    ] = None,
    store: Annotated[
        str | None,
        typer.Option(help="Skill store: SQLAlchemy URL (default: sqlite:///springline.db)."),
    ] = None,
    token: Annotated[
        str | None, typer.Option(help="Bearer token for REST (better: SPRINGLINE_TOKEN).")
    ] = None,
    auth: Annotated[
        str | None,
        typer.Option(help="auto | required | disabled (default: auto: token off loopback)."),
    ] = None,
    time_limit: Annotated[
        float | None, typer.Option(help="Seconds per solve (default: 30).")
    ] = None,
    max_nodes: Annotated[int | None, typer.Option(help="Largest N (default: 10000).")] = None,
    max_dimensions: Annotated[int | None, typer.Option(help="Largest d (default: 16).")] = None,
    max_demonstrations: Annotated[int | None, typer.Option(help="Most demonstrations.")] = None,
    max_samples: Annotated[int | None, typer.Option(help="Most sensitivity samples.")] = None,
    max_body_bytes: Annotated[int | None, typer.Option(help="Largest request body.")] = None,
    max_queue: Annotated[
        int | None, typer.Option(help="Solves waiting for a worker before 503 (default: 32).")
    ] = None,
    timeout_keep_alive: Annotated[
        float | None, typer.Option(help="Seconds an idle keep-alive connection stays (default: 5).")
    ] = None,
    timeout_headers: Annotated[
        float | None, typer.Option(help="Seconds to send a request's headers (default: 10).")
    ] = None,
    timeout_body: Annotated[
        float | None, typer.Option(help="Seconds to send a request's body (default: 30).")
    ] = None,
    limit_concurrency: Annotated[
        int | None,
        typer.Option(help="Open connections at once; idle ones are closed first (default: 512)."),
    ] = None,
    worker_max_rss: Annotated[
        int | None,
        typer.Option(help="MiB past which a solver worker is replaced (default: 512)."),
    ] = None,
    instance: Annotated[str | None, typer.Option(help="Instance id (default: random).")] = None,
    zenoh: Annotated[
        bool | None,
        typer.Option("--zenoh/--no-zenoh", help="Run the zenoh front end (default: on)."),
    ] = None,
    mode: Annotated[
        str | None,
        typer.Option(
            help="zenoh mode: auto | peer | client (default auto: a client when one --connect "
            "is given without --listen, else a peer; a peer that reaches a router is refused)."
        ),
    ] = None,
    connect: Annotated[
        list[str] | None, typer.Option(help="zenoh endpoint to connect to (repeat).")
    ] = None,
    listen: Annotated[
        list[str] | None,
        typer.Option(help="zenoh endpoint to listen on (default: tcp/127.0.0.1:7448)."),
    ] = None,
    zenoh_config: Annotated[
        Path | None, typer.Option(help="zenoh JSON5 config file (TLS, access control).")
    ] = None,
    insecure: Annotated[
        bool,
        typer.Option(
            "--insecure",
            help="Allow a zenoh listen endpoint off loopback without --zenoh-config "
            "(no TLS, no access control: anyone who reaches it may change skills).",
        ),
    ] = False,
    log_level: Annotated[str | None, typer.Option(help="Log level (default: info).")] = None,
) -> None:
    """Serve the REST API and the zenoh queryables (every option also reads SPRINGLINE_<NAME>)."""

    from pydantic import ValidationError

    from springline.service.settings import Settings

    given = {
        "host": host,
        "port": port,
        "workers": workers,
        "store": store,
        "token": token,
        "auth": auth,
        "time_limit": time_limit,
        "max_nodes": max_nodes,
        "max_dimensions": max_dimensions,
        "max_demonstrations": max_demonstrations,
        "max_samples": max_samples,
        "max_body_bytes": max_body_bytes,
        "max_queue": max_queue,
        "timeout_keep_alive": timeout_keep_alive,
        "timeout_headers": timeout_headers,
        "timeout_body": timeout_body,
        "limit_concurrency": limit_concurrency,
        "worker_max_rss": worker_max_rss,
        "insecure": insecure or None,
        "instance": instance,
        "zenoh": zenoh,
        "zenoh_mode": mode,
        "zenoh_connect": [e for e in connect if e] if connect else None,
        "zenoh_listen": [e for e in listen if e] if listen else None,
        "zenoh_config": zenoh_config,
        "log_level": log_level,
    }
    try:
        settings = Settings(**{k: v for k, v in given.items() if v is not None})
    except ValidationError as exc:
        for err in exc.errors(include_url=False):
            where = ".".join(map(str, err["loc"])) or "settings"
            typer.echo(f"springline serve: {where}: {err['msg']}", err=True)
        raise typer.Exit(2) from None
    if settings.zenoh:
        from springline.schemas.topology import TopologyError
        from springline.service.zenoh_session import preflight

        try:
            preflight(settings)
        except TopologyError as exc:
            typer.echo(f"springline serve: zenoh_{exc.field}: {exc}", err=True)
            raise typer.Exit(2) from None
        except Exception as exc:  # zenoh refused the file or an endpoint: one line, its code
            from springline.service.startup import zenoh_error

            failure = zenoh_error(exc, settings.zenoh_config)
            typer.echo(f"springline serve: {failure}", err=True)
            raise typer.Exit(failure.code) from None
    _run(settings)


def _run(settings: object) -> None:
    """Serve; a start-up failure (store, HTTP port, zenoh) is one line and its exit code
    (`springline.schemas.errors.EXIT_CODES`)."""
    from springline.service.__main__ import main
    from springline.service.startup import StartupError

    try:
        main(settings)  # type: ignore[arg-type]
    except StartupError as exc:
        typer.echo(f"springline serve: {exc}", err=True)
        raise typer.Exit(exc.code) from None
