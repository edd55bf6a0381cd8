"""The combinations the topology does not support are refused at start, each with a message
saying what to change; what is unreachable is named (a 503 naming the key, not a 404).

- a peer that reaches a router (gossip on or off): peers behind a router reach each other only
  when they can also connect directly, so every process refuses it (service, bridge, mock
  robot, the CLI's execute, health, skills and record, SDK);
- a client that listens, or that has nothing to connect to;
- a stored reproduction that no service answers: 503 `no-service` naming the key.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
import zenoh
from topology_support import (
    Processes,
    alive,
    endpoint,
    free_port,
    observer,
    problem,
    router_file,
    springline,
    wait_for,
)

import springline.client as sdk
from springline.cli.topology import router_config
from springline.schemas.topology import TopologyError

REQUEST = json.dumps({"reproduction": [[0.2, -0.3, 0.75], [0.21, -0.3, 0.75]]})


@pytest.fixture(scope="module", params=["gossip-on", "gossip-off"])
def router(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    """A router session in this process, opened with docker/zenoh/router.json5 (or its
    gossip-off variant) on a free port: its endpoint."""
    tmp = tmp_path_factory.mktemp("router")
    where = endpoint(free_port())
    cfg = router_config(router_file(tmp, gossip=request.param == "gossip-on"), [where])
    with zenoh.open(cfg):
        yield where


def _run_all(commands: dict[str, list[str]], stdin: str = REQUEST) -> dict[str, tuple[int, str]]:
    """Run every command at once (they start in parallel); each one's exit code and stderr."""
    procs = {
        name: subprocess.Popen(
            springline(*args),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, args in commands.items()
    }
    out = {}
    for name, proc in procs.items():
        try:
            _, err = proc.communicate(stdin if name == "execute" else None, timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f"{name} did not refuse: it kept running")
        out[name] = (proc.returncode, err)
    return out


def test_a_peer_through_a_router_is_refused_by_every_process(router: str, tmp_path: Path) -> None:
    peer = ["--mode", "peer", "--connect", router]
    store = f"sqlite:///{tmp_path / 's.db'}"
    results = _run_all(
        {
            "serve": ["serve", "--port", str(free_port()), "--store", store, *peer],
            "bridge": ["bridge", "--robot", "jaco2", *peer],
            "mock-robot": ["mock-robot", "--robot", "jaco2", *peer],
            "execute": ["execute", "-", *peer],
            "health": ["health", *peer],
            "skills": ["skills", "list", *peer],
            "record": ["record", "--out", str(tmp_path / "r.mcap"), *peer],
        }
    )
    for name, (code, err) in results.items():
        assert code == 2, f"{name} exited {code}: {err}"
        assert "peer mode through a router is not supported" in err, f"{name}: {err}"
        assert router in err and "--mode client" in err, f"{name}: {err}"
    with pytest.raises(TopologyError, match="peer mode through a router"):
        sdk.ZenohClient([router], mode="peer", wait=0)


def test_at_their_defaults_the_sdk_and_cli_are_clients_of_the_router(router: str) -> None:
    with sdk.ZenohClient([router], wait=0) as client:  # no service: it only must not refuse
        assert client.services(timeout=0.5) == []
        assert list(client.session.info.routers_zid())


def test_a_client_that_listens_or_connects_nowhere_is_refused(tmp_path: Path) -> None:
    store = f"sqlite:///{tmp_path / 's.db'}"
    here, there = endpoint(free_port()), endpoint(free_port())
    results = _run_all(
        {
            "serve": ["serve", "--port", str(free_port()), "--store", store, "--mode", "client"],
            "bridge": ["bridge", "--mode", "client", "--listen", here, "--connect", there],
        }
    )
    code, err = results["serve"]
    assert code == 2 and "client mode needs an endpoint to connect to" in err, err
    code, err = results["bridge"]
    assert code == 2 and "a zenoh client does not listen" in err, err
    assert problem(subprocess.CompletedProcess([], code, "", err))["errors"][0]["loc"] == ["listen"]
    with pytest.raises(TopologyError, match="does not listen"):
        sdk.ZenohClient([there], mode="client", listen=[here], wait=0)


def test_a_stored_reference_no_service_answers_is_a_503_naming_the_key(tmp_path: Path) -> None:
    procs = Processes(tmp_path / "logs")
    bridge = endpoint(free_port())
    procs.spawn("bridge", "bridge", "--robot", "jaco2", "--listen", bridge)
    try:
        session = observer(bridge)

        def up() -> bool:
            procs.check()
            return "bridge/jaco2" in alive(session)

        try:
            wait_for(up, 90, "the bridge")
        finally:
            session.close()
        request = {"reproduction": {"skill": "sk-1", "reproduction_id": "rp-1"}}
        result = subprocess.run(
            springline("execute", "-", "--connect", bridge, "--dry-run", "--timeout", "30"),
            input=json.dumps(request),
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        procs.stop()
    assert result.returncode == 8, result.stderr
    doc = problem(result)
    assert doc["status"] == 503 and doc["type"].endswith("/no-service"), doc
    assert "springline/v1/skills/sk-1/reproductions/rp-1" in doc["detail"], doc


def test_the_router_command_routes_for_clients_and_refuses_a_bad_file(tmp_path: Path) -> None:
    where = endpoint(free_port())
    procs = Processes(tmp_path / "logs")
    procs.spawn("router", "router", "--listen", where)  # the embedded configuration
    try:

        def routes() -> bool:
            procs.check()
            try:
                a = zenoh.open(_client(where))
            except zenoh.ZError:
                return False
            with a, zenoh.open(_client(where)) as b:
                got: list[bytes] = []
                sub = b.declare_subscriber("probe/x", lambda s: got.append(s.payload.to_bytes()))

                def received() -> list[bytes]:
                    a.put("probe/x", b"1")
                    return got

                wait_for(received, 10, "a sample routed from one client to the other")
                sub.undeclare()
                return bool(list(a.info.routers_zid()))

        assert wait_for(routes, 60, "the router")
    finally:
        procs.stop()
    bad = tmp_path / "peer.json5"
    bad.write_text('{mode: "peer"}')
    result = subprocess.run(
        springline("router", "--config", str(bad)), capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and 'set mode: "router"' in result.stderr


def _client(where: str) -> zenoh.Config:
    from springline.bridge.zenoh_config import make_config

    return make_config([], [where], "client", connect_timeout=0.5)
