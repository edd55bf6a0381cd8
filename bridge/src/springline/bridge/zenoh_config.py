"""Zenoh session configuration for the robot side: hermetic by default.

Peer mode, multicast scouting off, explicit endpoints (a peer otherwise listens on every
interface): ROBOTICS.md 1.1. Gossip scouting stays on so that peers which connect to one
common peer learn each other's explicit endpoints and connect directly (a peer does not route
between two other peers). A short lease makes a hung process visible within about a second.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import zenoh

DEFAULT_BRIDGE_LISTEN = "tcp/127.0.0.1:7448"


def make_config(
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    mode: str = "peer",
    lease_ms: int = 1000,
) -> zenoh.Config:
    """A zenoh config with explicit endpoints and multicast scouting off."""
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"zenoh mode must be peer, client or router, got {mode!r}")
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    cfg.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    return cfg


def open_session(
    listen: Sequence[str] = (), connect: Sequence[str] = (), mode: str = "peer"
) -> zenoh.Session:
    """Open a session with `make_config` (synchronous)."""
    return zenoh.open(make_config(listen, connect, mode))
