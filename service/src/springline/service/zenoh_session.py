"""The service's zenoh session config (the shared defaults of `springline.schemas.topology`, or
a JSON5 file) and the start-up check that refuses a peer reaching a router.

Kept apart from the front end so that `springline serve` can check the topology before it
loads the service.
"""

from __future__ import annotations

import json

import zenoh

from springline.schemas.topology import check_routers, session_settings

from .settings import Settings


def session_config(settings: Settings) -> zenoh.Config:
    """The session config: the shared defaults (explicit endpoints, gossip on, multicast off,
    mode auto), or a JSON5 file whose mode and endpoints only explicit settings override."""
    if settings.zenoh_config is None:
        cfg = zenoh.Config()
        mode = settings.resolved_zenoh_mode
        defaults = session_settings(mode, settings.listen_endpoints, settings.zenoh_connect)
        for key, value in defaults.items():
            cfg.insert_json5(key, json.dumps(value))
        cfg.insert_json5("transport/link/rx/max_message_size", str(max_message_size(settings)))
        return cfg
    cfg = zenoh.Config.from_file(str(settings.zenoh_config))
    if "zenoh_mode" in settings.model_fields_set and settings.zenoh_mode != "auto":
        cfg.insert_json5("mode", json.dumps(settings.zenoh_mode))
    if settings.zenoh_connect:
        cfg.insert_json5("connect/endpoints", json.dumps(settings.zenoh_connect))
    if settings.zenoh_listen is not None:
        cfg.insert_json5("listen/endpoints", json.dumps(settings.listen_endpoints))
    return cfg


def max_message_size(settings: Settings) -> int:
    """The largest zenoh message the session takes in: room for a body at the limit (which
    is then answered 413 by the front end) and framing, no more."""
    return 2 * settings.max_body_bytes + 64 * 1024


def check_session(cfg: zenoh.Config, session: zenoh.Session) -> None:
    """Refuse (TopologyError) a peer session that reached a router: see schemas.topology."""
    connect = json.loads(cfg.get_json("connect/endpoints"))
    check_routers(
        json.loads(cfg.get_json("mode")) or "peer",
        list(session.info.routers_zid()),
        [str(e) for e in connect] if isinstance(connect, list) else [],
    )


def preflight(settings: Settings) -> None:
    """Before the service starts: open a session like the front end's, listening nowhere, and
    refuse (TopologyError) a peer that reaches a router. Only a peer that connects can."""
    cfg = session_config(settings)
    if json.loads(cfg.get_json("mode")) == "client" or not json.loads(
        cfg.get_json("connect/endpoints")
    ):
        return
    cfg.insert_json5("listen/endpoints", "[]")
    with zenoh.open(cfg) as session:
        check_session(cfg, session)
