"""One set of zenoh defaults: the service's, the bridge's (and mock robot's and CLI's) and the
SDK's session configs agree on every shared setting, and `auto` resolves the same way."""

from __future__ import annotations

import json

import pytest

from springline.bridge.zenoh_config import make_config
from springline.client._zenoh import client_config
from springline.schemas.topology import TopologyError, resolve_mode, session_settings
from springline.service.settings import Settings
from springline.service.zenoh_session import session_config

SHARED = (
    "mode",
    "scouting/multicast/enabled",
    "scouting/gossip/enabled",
    "listen/endpoints",
    "connect/endpoints",
    "transport/link/tx/lease",
    "connect/timeout_ms",
)
A, B = "tcp/127.0.0.1:17001", "tcp/127.0.0.1:17002"


def values(cfg) -> dict[str, object]:
    return {key: json.loads(cfg.get_json(key)) for key in SHARED}


@pytest.mark.parametrize(
    ("mode", "listen", "connect", "resolved"),
    [
        (None, [], [A], "client"),  # only connecting to one endpoint: a client
        ("auto", [], [A], "client"),
        (None, [B], [A], "peer"),  # listening: a peer
        (None, [], [A, B], "peer"),  # several endpoints at once: a peer
        ("peer", [], [A], "peer"),
        ("client", [], [A, B], "client"),  # alternatives, tried in turn
    ],
)
def test_auto_resolves_alike_everywhere(mode, listen, connect, resolved) -> None:
    assert resolve_mode(mode, listen, connect) == resolved
    bridge = values(make_config(listen, connect, mode))
    service = values(
        session_config(
            Settings(
                zenoh_connect=connect,
                **({"zenoh_listen": listen} if listen else {}),
                **({"zenoh_mode": mode} if mode else {}),
            )
        )
    )
    sdk = values(client_config(connect, mode or "auto", listen or None))
    # each process's own listen default (a peer given none): the service 7448, the SDK none
    listens = [bridge.pop("listen/endpoints"), service.pop("listen/endpoints")]
    listens.append(sdk.pop("listen/endpoints"))
    assert bridge == service == sdk
    assert bridge["mode"] == resolved
    if resolved == "client":
        assert listens == [[], [], []]
    elif listen:
        assert listens == [listen, listen, listen]
    else:
        assert listens == [[], ["tcp/127.0.0.1:7448"], []]
    assert bridge["scouting/multicast/enabled"] is False
    assert bridge["scouting/gossip/enabled"] is True
    assert bridge["transport/link/tx/lease"] == 1000


@pytest.mark.parametrize(
    ("mode", "listen", "connect", "field", "words"),
    [
        ("client", [], [], "connect", "needs an endpoint to connect to"),
        ("client", [B], [A], "listen", "does not listen"),
        ("router-ish", [], [A], "mode", "must be auto, peer or client"),
    ],
)
def test_what_cannot_work_is_refused_naming_the_setting(mode, listen, connect, field, words):
    with pytest.raises(TopologyError, match=words) as caught:
        resolve_mode(mode, listen, connect)
    assert caught.value.field == field
    with pytest.raises(TopologyError):
        make_config(listen, connect, mode)
    with pytest.raises(ValueError) as refused:  # the service's settings refuse it too
        Settings(zenoh_mode=mode, zenoh_connect=connect, zenoh_listen=listen or None)
    if mode == "client":
        assert words in str(refused.value)


def test_a_client_waits_for_its_endpoint_a_peer_retries_in_the_background() -> None:
    client = session_settings("client", [], [A])
    assert client["connect/timeout_ms"] == 10_000 and client["listen/endpoints"] == []
    assert "connect/timeout_ms" not in session_settings("peer", [B], [A])
