"""Zenoh sessions of the robot side, built from the shared defaults (`springline.schemas.topology`).

Multicast scouting off, explicit endpoints, gossip on, a 1 s lease (a hung process shows
within about a second), and mode `auto`: a process that only connects is a client, one that
listens a peer; a peer that finds a router among its connections is refused (TopologyError).

A JSON5 file (`--zenoh-config`: TLS, mutual certificates, access control) replaces these
defaults; the mode and endpoints given explicitly still override the file's, and zenoh's
default 10 s lease is shortened to the same 1 s (a file that sets any other lease keeps it).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import zenoh

from springline.schemas.topology import (
    LEASE_MS,
    TopologyError,
    check_routers,
    resolve_mode,
    session_settings,
)

DEFAULT_BRIDGE_LISTEN = "tcp/127.0.0.1:7450"  # the service takes 7448, a zenohd router 7447
ZENOH_DEFAULT_LEASE_MS = 10000

__all__ = ["DEFAULT_BRIDGE_LISTEN", "TopologyError", "config_from_file", "make_config"]


def apply(cfg: zenoh.Config, settings: dict[str, object]) -> zenoh.Config:
    """Insert `settings` (zenoh paths to values) into `cfg`."""
    for key, value in settings.items():
        cfg.insert_json5(key, json.dumps(value))
    return cfg


def make_config(
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    mode: str | None = "auto",
    lease_ms: int = LEASE_MS,
    connect_timeout: float | None = None,
) -> zenoh.Config:
    """The shared hermetic config for `mode` (auto: client when only connecting); a client
    waits `connect_timeout` seconds (default 10) for its endpoint."""
    resolved = resolve_mode(mode, list(listen), list(connect))
    wait = {} if connect_timeout is None else {"connect_timeout_ms": int(connect_timeout * 1000)}
    return apply(zenoh.Config(), session_settings(resolved, listen, connect, lease_ms, **wait))


def config_from_file(
    path: str | Path,
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    mode: str | None = None,
    lease_ms: int = LEASE_MS,
) -> zenoh.Config:
    """The file's config, with the mode and endpoints that are given (not None) put over it
    (mode `auto` or None keeps the file's)."""
    cfg = zenoh.Config.from_file(str(path))
    if listen is not None:
        cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect is not None:
        cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if mode not in (None, "auto"):
        resolve_mode(mode, _endpoints(cfg, "listen"), _endpoints(cfg, "connect"))
        cfg.insert_json5("mode", json.dumps(mode))
    if json.loads(cfg.get_json("transport/link/tx/lease")) == ZENOH_DEFAULT_LEASE_MS:
        cfg.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    return cfg


def _endpoints(cfg: zenoh.Config, which: str) -> list[str]:
    """The `which` (listen or connect) endpoints of `cfg` (a per-mode table counts as none)."""
    value = json.loads(cfg.get_json(f"{which}/endpoints"))
    return [str(e) for e in value] if isinstance(value, list) else []


def default_listen(mode: str | None, connect: Sequence[str] | None) -> bool:
    """True when a process with these options listens on its built-in default endpoint: it is
    (or resolves to) a peer; `auto` with one --connect endpoint alone resolves to a client."""
    return mode == "peer" or (mode in (None, "auto") and len(connect or []) != 1)


def open_session(
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    mode: str | None = None,
    config_file: str | Path | None = None,
    connect_timeout: float | None = None,
) -> zenoh.Session:
    """Open a session with `make_config` (None: none, auto), or `config_from_file` from a file
    (None: the file's); a peer that reached a router is closed and refused (TopologyError)."""
    if config_file is None:
        cfg = make_config(listen or (), connect or (), mode, connect_timeout=connect_timeout)
    else:
        cfg = config_from_file(config_file, listen, connect, mode)
    session = zenoh.open(cfg)
    resolved = json.loads(cfg.get_json("mode")) or "peer"
    try:
        check_routers(resolved, list(session.info.routers_zid()), _endpoints(cfg, "connect"))
    except TopologyError:
        session.close()
        raise
    return session
