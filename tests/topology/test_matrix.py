"""The topology matrix: service, bridge, mock robot, SDK and CLI reach each other directly and
through a router (gossip on or off), at their defaults and in each supported mode.

One stack of real processes per topology (module fixture, shared by its tests), with two
jaco2 arms (`--robot-id`) whose processes run in different modes, so that every mode of every
process is exercised in every topology:

- direct: each bridge connects to the service (a peer), each robot to its bridge, the SDK and
  the operator's commands (`health`, `skills`) to the service, the CLI (`execute`, `record`)
  to a bridge; arm a: bridge default, robot client, CLI default; arm b:
  bridge, robot (listening) and CLI peers; the SDK at its default, peer and client.
- router-gossip-on / router-gossip-off: every process connects to the router only; arms left
  and right: one of bridge and robot explicitly `--mode client`, the other at its default
  (auto), swapped between the arms and between the two routers; the SDK default and client.

The combinations that cannot work (a peer through a router, a listening or unconnected
client) are refused at start: test_refusals.py.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from topology_support import (
    Processes,
    alive,
    endpoint,
    final_status,
    free_port,
    observer,
    problem,
    router_file,
    run_cli,
    wait_alive,
    wait_for,
    wait_ready,
)

import springline.client as sdk
from springline.recording.recorder import topic_prefix

CELLS: dict[str, dict[str, Any]] = {
    "direct": {
        "service": "peer",
        "sdk": [None, "peer", "client"],
        "arms": {"a": (None, "client", None), "b": ("peer", "peer", "peer")},
    },
    "router-gossip-on": {
        "service": "client",
        "sdk": [None, "client"],
        "arms": {"left": (None, "client", "client"), "right": ("client", None, None)},
    },
    "router-gossip-off": {
        "service": None,
        "sdk": ["client", None],
        "arms": {"left": ("client", None, None), "right": (None, "client", "client")},
    },
}
"""Per topology: the zenoh mode of the service, the SDK's modes, and per arm (robot id) the
bridge's, the mock robot's and the CLI's (None: the mode is not given, auto)."""


def _mode(mode: str | None) -> list[str]:
    return [] if mode is None else ["--mode", mode]


@dataclass
class Stack:
    """One topology's processes: where the SDK and each arm's CLI connect, the service's URL."""

    cell: str
    url: str
    sdk_entry: str
    cli_entries: dict[str, str]
    instance: str
    arms: list[str]
    procs: Processes
    session: Any = None
    spec: dict[str, Any] = field(default_factory=dict)

    def sdks(self, **options: Any) -> list[sdk.ZenohClient]:
        """One ZenohClient per SDK mode of the topology (None: the default)."""
        return [
            sdk.ZenohClient([self.sdk_entry], **({} if m is None else {"mode": m}), **options)
            for m in self.spec["sdk"]
        ]

    def sdk(self) -> sdk.ZenohClient:
        """A ZenohClient at its default mode."""
        return sdk.ZenohClient([self.sdk_entry])

    def execute(self, request: dict, arm: str, tmp: Path, *args: str):
        """`springline execute` of `request` on `arm` through its CLI entry, in its CLI mode."""
        path = tmp / f"request-{arm}-{time.monotonic_ns()}.json"
        path.write_text(json.dumps(request))
        return run_cli(
            "execute",
            str(path),
            "--connect",
            self.cli_entries[arm],
            "--robot-id",
            arm,
            "--timeout",
            "30",
            "--quiet",
            *_mode(self.spec["arms"][arm][2]),
            *args,
        )


def _wait_port(port: int, procs: Processes) -> None:
    def accepts() -> bool:
        procs.check()
        with socket.socket() as s:
            return s.connect_ex(("127.0.0.1", port)) == 0

    wait_for(accepts, 90, f"port {port}", poll=0.1)  # as wait_ready: a start on a loaded machine


@pytest.fixture(scope="module", params=list(CELLS))
def stack(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    cell = request.param
    spec = CELLS[cell]
    tmp = tmp_path_factory.mktemp(cell)
    procs = Processes(tmp / "logs")
    http, instance = free_port(), f"svc-{cell}"
    service = [
        "serve",
        "--port",
        str(http),
        "--workers",
        "1",
        "--instance",
        instance,
        "--store",
        f"sqlite:///{tmp / 'skills.db'}",
        "--log-level",
        "warning",
        *_mode(spec["service"]),
    ]
    arms = list(spec["arms"])
    # as in tests/bridge: a loaded CI machine can stall a process past the default 0.1 s
    # watchdog; these tests judge connectivity, not that bound
    watchdog = ["--watchdog", "0.4"]
    try:
        if cell.startswith("router"):
            router = free_port()
            entry = endpoint(router)
            config = router_file(tmp, gossip=cell == "router-gossip-on")
            procs.spawn("router", "router", "--config", str(config), "--listen", entry)
            _wait_port(router, procs)
            procs.spawn("service", *service, "--connect", entry)
            for arm, (bridge_mode, robot_mode, _) in spec["arms"].items():
                common = ["--robot", "jaco2", "--robot-id", arm, "--connect", entry]
                procs.spawn(f"bridge-{arm}", "bridge", *common, *watchdog, *_mode(bridge_mode))
                procs.spawn(f"robot-{arm}", "mock-robot", *common, *_mode(robot_mode))
            sdk_entry, cli_entries = entry, dict.fromkeys(arms, entry)
        else:
            sdk_entry = endpoint(free_port())
            procs.spawn("service", *service, "--listen", sdk_entry)
            cli_entries = {arm: endpoint(free_port()) for arm in arms}
            for arm, (bridge_mode, _, _) in spec["arms"].items():
                procs.spawn(
                    f"bridge-{arm}",
                    *("bridge", "--robot", "jaco2", "--robot-id", arm),
                    *("--listen", cli_entries[arm], "--connect", sdk_entry, *watchdog),
                    *_mode(bridge_mode),
                )
            for arm, (_, robot_mode, _) in spec["arms"].items():
                _wait_port(int(cli_entries[arm].rsplit(":", 1)[1]), procs)
                # a peer that others must reach listens (peers do not relay for other peers)
                listen = ["--listen", endpoint(free_port())] if robot_mode == "peer" else []
                procs.spawn(
                    f"robot-{arm}",
                    *("mock-robot", "--robot", "jaco2", "--robot-id", arm),
                    *("--connect", cli_entries[arm], *listen, *_mode(robot_mode)),
                )
        url = f"http://127.0.0.1:{http}"
        wait_ready(url, procs)
        session = observer(sdk_entry)
        names = {f"service/{instance}"} | {
            f"{role}/{a}" for a in arms for role in ("bridge", "robot")
        }
        wait_alive(session, names, procs)
        yield Stack(cell, url, sdk_entry, cli_entries, instance, arms, procs, session, spec)
        session.close()
    finally:
        procs.stop()


def _rest_tool() -> np.ndarray:
    from springline.bridge.model import RobotModel

    model = RobotModel("jaco2")
    return np.asarray(model.fk_position(model.rest), dtype=float)


def _stored_path(client: sdk.ZenohClient, name: str) -> tuple[str, str]:
    """A skill (a 3 cm straight move from the rest posture's tool position) and one stored
    reproduction of it: their ids."""
    start = _rest_tool()
    points = [(start + np.array([0.03, 0.0, -0.01]) * s).tolist() for s in np.linspace(0, 1, 8)]
    skill = client.create_skill(name, [{"points": points}])
    stored = client.reproduce_skill(skill.id, {"constraints": []})
    return skill.id, stored.id


def test_the_sdk_in_every_mode_reaches_the_service(stack: Stack) -> None:
    for client in stack.sdks():
        with client:
            assert stack.instance in client.services()
            assert client.limits().max_nodes > 0
            skill = client.create_skill("topology-probe", [{"points": [[0, 0], [1, 1], [2, 0]]}])
            assert client.get_skill(skill.id).name == "topology-probe"


def test_the_sdk_in_every_mode_sees_every_robot(stack: Stack) -> None:
    for client in stack.sdks():
        states: dict[str, list[dict]] = {arm: [] for arm in stack.arms}
        with client:
            subs = [client.subscribe_joint_state(a, states[a].append) for a in stack.arms]
            try:
                wait_for(lambda got=states: all(len(s) >= 3 for s in got.values()), 30, "states")
            finally:
                for sub in subs:
                    sub.close()
        for arm, got in states.items():
            assert len(got[-1]["position"]) == 7, arm


def test_the_cli_executes_a_stored_reproduction(stack: Stack, tmp_path: Path) -> None:
    arm = stack.arms[0]
    with stack.sdk() as client:
        skill, reproduction = _stored_path(client, f"move-{stack.cell}")
    request = {"reproduction": {"skill": skill, "reproduction_id": reproduction}}
    result = stack.execute(request, arm, tmp_path)
    assert result.returncode == 0, result.stderr
    status = final_status(result)
    assert status["state"] == "done" and status["robot"] == arm


def test_the_operator_commands_at_their_default_mode_reach_the_service(stack: Stack) -> None:
    # `--mode` left at auto: a client of the one endpoint, the service itself or the router
    entry = ["--connect", stack.sdk_entry]
    health = run_cli("health", "--ready", *entry, "--timeout", "30")
    assert health.returncode == 0, health.stderr
    assert json.loads(health.stdout)["instance"] == stack.instance
    with stack.sdk() as client:
        skill = client.create_skill(f"cli-{stack.cell}", [{"points": [[0, 0], [1, 1], [2, 0]]}])
    got = run_cli("skills", "get", skill.id, *entry)
    assert got.returncode == 0, got.stderr
    assert json.loads(got.stdout)["name"] == f"cli-{stack.cell}"


def test_record_at_its_default_mode_records_an_arm(stack: Stack, tmp_path: Path) -> None:
    arm = stack.arms[0]
    out = tmp_path / "arm.mcap"
    where = ["--connect", stack.cli_entries[arm], "--robot", arm, "--duration", "2"]
    done = run_cli("record", "--out", str(out), *where)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["file"] == str(out) and out.stat().st_size > 0
    assert summary["messages"].get(f"{topic_prefix(arm)}/joint_state", 0) > 10, summary


def test_an_unknown_stored_reproduction_is_the_services_404(stack: Stack, tmp_path: Path) -> None:
    with stack.sdk() as client:
        skill = client.create_skill("unknown-probe", [{"points": [[0, 0, 0], [0.1, 0, 0]]}])
    request = {"reproduction": {"skill": skill.id, "reproduction_id": "no-such-reproduction"}}
    result = stack.execute(request, stack.arms[0], tmp_path, "--dry-run")
    assert result.returncode == 8, result.stderr
    doc = problem(result)
    assert doc["status"] == 404 and doc["type"].endswith("/not-found"), doc


def test_two_jaco2_arms_on_one_network_move_apart(stack: Stack, tmp_path: Path) -> None:
    still, moving = stack.arms
    positions: dict[str, list[list[float]]] = {still: [], moving: []}
    lock = threading.Lock()

    def on_state(arm: str):
        def record(sample: Any) -> None:
            with lock:
                positions[arm].append(json.loads(sample.payload.to_bytes())["position"])

        return record

    subs = [
        stack.session.declare_subscriber(f"springline/v1/robots/{a}/joint_state", on_state(a))
        for a in (still, moving)
    ]
    try:
        with stack.sdk() as client:
            skill, reproduction = _stored_path(client, f"two-arms-{stack.cell}")
        request = {"reproduction": {"skill": skill, "reproduction_id": reproduction}}
        result = stack.execute(request, moving, tmp_path)
    finally:
        for sub in subs:
            sub.undeclare()
    assert result.returncode == 0, result.stderr
    assert final_status(result)["robot"] == moving
    with lock:
        q_still, q_moving = (np.array(positions[a]) for a in (still, moving))
    assert len(q_still) > 10 and len(q_moving) > 10
    assert np.ptp(q_still, axis=0).max() == 0.0, f"{still} moved with {moving}'s execution"
    assert np.ptp(q_moving, axis=0).max() > 1e-3, f"{moving} did not move"
    assert {f"bridge/{still}", f"bridge/{moving}"} <= alive(stack.session)
