"""The compose stack as processes on loopback: the same commands as docker/compose.yaml, with
the container addresses replaced by loopback ones, then `springline demo` against them.

A router (`springline router --config docker/zenoh/router.json5`), PostgreSQL (the CI cluster
of scripts/ci-services.sh), two service instances sharing it, the bridge and the mock robot,
every one a zenoh client of the router.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from support.pg import fresh_database
from topology_support import (
    REPO,
    ROUTER_CONFIG,
    Processes,
    compose,
    endpoint,
    free_port,
    observer,
    run_cli,
    wait_alive,
    wait_for,
    wait_ready,
)

ROUTER = "tcp/zenoh:7447"
SHARED_DATA = REPO.parent / "shared" / "data"


def override(args: list[str], values: dict[str, str]) -> list[str]:
    """A compose command with the values of the options in `values` replaced."""
    out = list(args)
    for i, arg in enumerate(out[:-1]):
        if arg in values:
            out[i + 1] = values[arg]
    return out


@pytest.fixture(scope="module")
def pg_url() -> Iterator[str]:
    """A fresh PostgreSQL database for the module (the two services share it)."""
    with fresh_database("sl_stack") as url:
        yield url


@pytest.fixture(scope="module")
def data_env() -> dict[str, str]:
    """SPRINGLINE_DATA for the demo: none when the package finds the recordings, else the
    shared folder beside the checkout; skip when neither has them."""
    from springline.engine.examples.data import find_data_dir

    if find_data_dir() is not None:
        return {}
    if (SHARED_DATA / "jaco_box_pushing.h5").exists():
        return {"SPRINGLINE_DATA": str(SHARED_DATA)}
    pytest.skip("the demo needs the Jaco2 recordings: not in data/ nor in ../shared/data")


@pytest.fixture(scope="module")
def stack(pg_url: str, data_env: dict[str, str], tmp_path_factory: pytest.TempPathFactory):
    services = compose()["services"]
    tmp = tmp_path_factory.mktemp("stack")
    procs = Processes(tmp / "logs", env={"SPRINGLINE_STORE": pg_url, **data_env})
    router_port = free_port()
    router = endpoint(router_port)
    procs.spawn("router", "router", "--config", str(ROUTER_CONFIG), "--listen", router)
    try:

        def listening() -> bool:
            procs.check()
            with socket.socket() as s:
                return s.connect_ex(("127.0.0.1", router_port)) == 0

        wait_for(listening, 30, "the router")
        urls = {}
        for name in ("service-a", "service-b"):
            port = free_port()
            values = {"--host": "127.0.0.1", "--port": str(port), "--connect": router}
            values["--workers"] = "1"  # two cores here
            procs.spawn(name, *override(services[name]["command"], values))
            urls[name] = f"http://127.0.0.1:{port}"
        for name in ("bridge", "mock-robot"):
            command = override(services[name]["command"], {"--connect": router})
            if name == "bridge":
                # as in tests/bridge: a loaded CI machine (2 cores, a Python router between
                # robot and bridge here) can stall a process past the default 0.1 s; the test
                # judges the stack's behaviour, not that bound
                command += ["--watchdog", "0.4"]
            procs.spawn(name, *command)
        for url in urls.values():
            wait_ready(url, procs)
        session = observer(router)
        try:
            names = {"service/service-a", "service/service-b", "bridge/jaco2", "robot/jaco2"}
            wait_alive(session, names, procs)
        finally:
            session.close()
        yield {"router": router, "urls": urls, "procs": procs, "tmp": tmp, "services": services}
    finally:
        procs.stop()


def test_the_two_instances_share_one_store(stack: dict) -> None:
    a, b = stack["urls"]["service-a"], stack["urls"]["service-b"]
    body = {"name": "shared", "demonstrations": [{"points": [[0, 0], [1, 1], [2, 0]]}]}
    created = httpx.post(f"{a}/v1/skills", json=body, timeout=30)
    assert created.status_code in (200, 201), created.text
    skill = created.json()["id"]
    fetched = httpx.get(f"{b}/v1/skills/{skill}", timeout=30)
    assert fetched.status_code == 200 and fetched.json()["name"] == "shared"
    assert {httpx.get(f"{u}/healthz", timeout=10).json()["instance"] for u in (a, b)} == {
        "service-a",
        "service-b",
    }


def test_the_demo_runs_against_the_stack(stack: dict) -> None:
    out: Path = stack["tmp"] / "demo"
    values = {
        "--service-url": stack["urls"]["service-a"],
        "--connect": stack["router"],
        "--output": str(out),
    }
    command = override(stack["services"]["demo"]["command"], values)
    result = run_cli(*command, timeout=600, env=stack["procs"].env)
    assert result.returncode == 0, f"{result.stdout[-2000:]}\n{result.stderr[-2000:]}"
    report = json.loads((out / "report.json").read_text())
    assert report["state"] == "done", report
    assert report["joint_limit_violations"] == 0
    assert report["final_tool_error_m"] < 0.01
