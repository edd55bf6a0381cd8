"""Zenoh session configuration for the robot side: hermetic by default.

Peer mode, multicast scouting off, explicit endpoints (a peer otherwise listens on every
interface): ROBOTICS.md 1.1. Gossip scouting stays on so that peers which connect to one
common peer learn each other's explicit endpoints and connect directly (a peer does not route
between two other peers). A short lease makes a hung process visible within about a second.

A JSON5 file (`--zenoh-config`: TLS, mutual certificates, access control) replaces these
defaults; the mode and endpoints given explicitly still override the file's, and zenoh's
default 10 s lease is shortened to the same 1 s (a file that sets any other lease keeps it).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import zenoh

DEFAULT_BRIDGE_LISTEN = "tcp/127.0.0.1:7450"  # the service takes 7448, a zenohd router 7447
ZENOH_DEFAULT_LEASE_MS = 10000


def make_config(
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    mode: str = "peer",
    lease_ms: int = 1000,
) -> zenoh.Config:
    """A zenoh config with explicit endpoints and multicast scouting off."""
    _check_mode(mode)
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    cfg.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    return cfg


def _check_mode(mode: str) -> None:
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"zenoh mode must be peer, client or router, got {mode!r}")


def config_from_file(
    path: str | Path,
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    mode: str | None = None,
    lease_ms: int = 1000,
) -> zenoh.Config:
    """The file's config, with the mode and endpoints that are given (not None) put over it."""
    cfg = zenoh.Config.from_file(str(path))
    if mode is not None:
        _check_mode(mode)
        cfg.insert_json5("mode", json.dumps(mode))
    if listen is not None:
        cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect is not None:
        cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if json.loads(cfg.get_json("transport/link/tx/lease")) == ZENOH_DEFAULT_LEASE_MS:
        cfg.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    return cfg


def open_session(
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    mode: str | None = None,
    config_file: str | Path | None = None,
) -> zenoh.Session:
    """Open a session with `make_config` (None: none, peer), or `config_from_file` from a file
    (None: the file's)."""
    if config_file is None:
        return zenoh.open(make_config(listen or (), connect or (), mode or "peer"))
    return zenoh.open(config_from_file(config_file, listen, connect, mode))
