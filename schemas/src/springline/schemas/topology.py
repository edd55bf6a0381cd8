"""The zenoh topology every Springline process shares: one set of session defaults and rules.

The service, the bridge, the mock robot, the SDK and the CLI all build their zenoh sessions
from `session_settings`, so they fit together directly and through a router alike:

- multicast scouting off, explicit endpoints only (a peer otherwise listens everywhere);
- gossip scouting on, so peers that meet at one peer learn each other's endpoints;
- a 1 s lease, so a hung process shows within about a second;
- mode `auto` (the default): a process that connects to one endpoint and listens on none is
  a zenoh *client*, any other a *peer*. A client is routed by what it connects to (a router,
  or a listening peer), whatever the router's gossip setting; it keeps one connection, so a
  process that must reach several peers directly is a peer. Peers connected only through a
  router reach each other only when they can also connect directly, so a peer that finds a
  router among its connections is refused at start (`check_routers`).

This module holds data and rules only (no zenoh import): each package applies the settings to
its own `zenoh.Config` with `insert_json5`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

MODES = ("auto", "peer", "client")
"""The modes a Springline process takes (`router` is the `springline router` command's)."""
LEASE_MS = 1000
CLIENT_CONNECT_TIMEOUT_MS = 10_000
"""How long a client waits for the endpoint it connects to (a router or peer starting late)."""
RETRY_INIT_MS, RETRY_MAX_MS = 250, 1000


class TopologyError(ValueError):
    """A zenoh mode and endpoints that cannot work together; the message says what to change.

    `field` names the setting at fault (`mode`, `listen` or `connect`)."""

    def __init__(self, message: str, field: str = "mode") -> None:
        super().__init__(message)
        self.field = field


def resolve_mode(mode: str | None, listen: Sequence[str], connect: Sequence[str]) -> str:
    """`peer` or `client` (or `router`) for `mode` with these endpoints; TopologyError if they
    cannot work together (a client that listens, or that connects nowhere)."""
    if mode in (None, "auto"):
        return "client" if len(connect) == 1 and not listen else "peer"
    if mode == "router":
        return mode
    if mode not in MODES:
        raise TopologyError(f"zenoh mode must be auto, peer or client, got {mode!r}")
    if mode == "client" and not connect:
        raise TopologyError(
            "zenoh client mode needs an endpoint to connect to (--connect: a router, or a "
            "listening peer such as the service or the bridge)",
            "connect",
        )
    if mode == "client" and listen:
        raise TopologyError(
            f"a zenoh client does not listen: drop --listen {' '.join(listen)} or run as a peer",
            "listen",
        )
    return mode


def session_settings(
    mode: str,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    lease_ms: int = LEASE_MS,
    connect_timeout_ms: int = CLIENT_CONNECT_TIMEOUT_MS,
) -> dict[str, Any]:
    """The config keys (zenoh paths) and values of a hermetic session in resolved `mode` (a
    client waits up to `connect_timeout_ms` for its endpoint, then fails to open)."""
    settings: dict[str, Any] = {
        "mode": mode,
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": True,
        "listen/endpoints": list(listen) if mode != "client" else [],
        "connect/endpoints": list(connect),
        "transport/link/tx/lease": int(lease_ms),
        "connect/retry": {
            "period_init_ms": RETRY_INIT_MS,
            "period_max_ms": RETRY_MAX_MS,
            "period_increase_factor": 2,
        },
    }
    if mode == "client":
        settings["connect/timeout_ms"] = int(connect_timeout_ms)
    return settings


def check_routers(mode: str, routers: Sequence[object], connect: Sequence[str]) -> None:
    """Refuse a peer whose session reached a router (`routers`: `session.info.routers_zid()`)."""
    if mode == "peer" and list(routers):
        where = ", ".join(connect) or "an endpoint"
        raise TopologyError(
            f"zenoh peer mode through a router is not supported ({where} leads to a router): "
            "peers behind a router reach each other only when they can also connect directly. "
            "Connect as a client: --mode client, or leave --mode at auto with one --connect "
            "endpoint and no --listen"
        )
