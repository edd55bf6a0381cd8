"""CLI command: `springline health`, a running service's state over HTTP or zenoh.

Prints the service's Health as JSON: `/healthz`, or with `--ready` `/readyz`, which also
checks the store (over zenoh the `health` key, with `--ready` `health?ready`, the store
checked too); with `--all` the Health of every instance (each `--url`, or every live zenoh
instance) as a list. Exit 0 when every instance answered (and, with `--ready`, is ready), 13
when one is not ready, 9 when one did not answer.
"""

from __future__ import annotations

from typing import Annotated, Any

import typer

from .service_client import (
    DEFAULT_MODE,
    ConnectOpt,
    ModeOpt,
    Target,
    TimeoutOpt,
    TokenOpt,
    UrlOpt,
    ZenohOpt,
    call,
    emit,
    target,
)


def register(root: typer.Typer) -> None:
    """Add `health` to the root app."""
    root.command()(health)


def health(
    ready: Annotated[
        bool, typer.Option("--ready", help="Exit 13 unless the service is ready for solves.")
    ] = False,
    every: Annotated[
        bool,
        typer.Option("--all", help="Every instance: each --url, or every live zenoh instance."),
    ] = False,
    url: UrlOpt = None,
    zenoh: ZenohOpt = False,
    connect: ConnectOpt = None,
    mode: ModeOpt = DEFAULT_MODE,
    token: TokenOpt = None,
    timeout: TimeoutOpt = 10.0,
) -> None:
    """A running service's health: instance, version, readiness, workers, store, zenoh."""
    from springline.schemas.errors import EXIT_NOT_READY, EXIT_UNREACHABLE

    where = target(url, zenoh, connect, mode, token, timeout)
    if not every:
        state = call(where, lambda c: _state(c, ready), retries=0)
        emit(state)
        if ready and not state.ready:
            raise typer.Exit(EXIT_NOT_READY)
        return
    states = _every(where, ready)
    emit(states)
    if any("error" in s for s in states) or not states:
        raise typer.Exit(EXIT_UNREACHABLE)
    if ready and not all(s["ready"] for s in states):
        raise typer.Exit(EXIT_NOT_READY)


def _state(client: Any, ready: bool) -> Any:
    """The Health; with `ready` the `/readyz` one (store checked too), over HTTP or zenoh."""
    return client.ready() if ready else client.health()


def _every(where: Target, ready: bool) -> list[dict[str, Any]]:
    """The health of each instance, or `{"url"|"instance", "error"}` for one that did not
    answer."""
    import springline.client as sdk

    out: list[dict[str, Any]] = []

    def one(name: str, key: str, client: Any) -> None:
        try:
            state = _state(client, ready).model_dump(mode="json", exclude_none=True)
            out.append({key: name, **state})
        except sdk.SpringlineError as exc:
            out.append({key: name, "error": str(exc) or type(exc).__name__})

    if where.zenoh:
        with where.client() as client:
            for instance in client.services():
                pinned = sdk.ZenohClient(
                    session=client.session, instance=instance, wait=0, retries=0
                )
                one(instance, "instance", pinned)
        return out
    for url in where.urls:
        with sdk.Client(url, token=where.token, timeout=where.timeout, retries=0) as client:
            one(url, "url", client)
    return out
