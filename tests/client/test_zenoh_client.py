"""`ZenohClient` against a real service over real zenoh sessions."""

from __future__ import annotations

import json
import threading
import time
from typing import Any

import pytest
import zenoh
from service_support import ServiceProcess, free_port

import springline.client as sdk


@pytest.fixture(scope="module")
def zclient(sdk_service: ServiceProcess):
    with sdk.ZenohClient([sdk_service.zenoh_endpoint]) as z:
        yield z


def test_operations(zclient: sdk.ZenohClient, sdk_service: ServiceProcess, problem: dict) -> None:
    result = zclient.reproduce(problem)
    assert isinstance(result, sdk.Reproduction)
    with sdk.Client(sdk_service.url) as http:
        over_http = http.reproduce(problem)
    assert result.model_dump(exclude={"solver"}) == over_http.model_dump(exclude={"solver"})
    assert len(zclient.sensitivity(problem=problem, constraint="via", samples=3).samples) == 3
    assert len(zclient.family(problem=problem, levels=[0.5]).reproductions) == 1
    assert zclient.limits().max_nodes == 2000
    assert zclient.health().ready
    ready = zclient.ready()  # health?ready: the store checked too, as /readyz
    assert ready.ready and ready.store == "sqlite"


def test_refusals(zclient: sdk.ZenohClient, problem: dict[str, Any]) -> None:
    problem["constraints"][0]["node"] = 500
    raw = sdk.ZenohClient(session=zclient.session, validate=False, wait=0)
    with pytest.raises(sdk.InvalidInputError) as info:
        raw.reproduce(problem)
    assert info.value.problem.errors[0].loc == ["constraints", 0, "node"]
    with pytest.raises(sdk.NotFoundError):
        zclient.get_skill("sk-none")


def test_instances_and_no_service(zclient: sdk.ZenohClient, problem: dict[str, Any]) -> None:
    # services() says who is alive now: on a loaded machine a 1 s lease can lapse and the
    # token come back a moment later
    assert zclient.wait_for_service(timeout=10)
    (instance,) = zclient.services()
    pinned = sdk.ZenohClient(session=zclient.session, instance=instance, wait=0)
    assert pinned.health().instance == instance
    nobody = sdk.ZenohClient(session=zclient.session, instance="nobody", wait=0, retries=0)
    with pytest.raises(sdk.NoServiceError) as info:
        nobody.reproduce(problem)
    key = "springline/v1/instances/nobody/reproduce"
    assert info.value.keys == [key] and info.value.endpoints == []
    assert key in str(info.value) and "the given session" in str(info.value)
    assert f"up to {nobody.timeout:g} s each" in str(info.value)


def test_no_service_names_the_endpoints_keys_and_time(sdk_service: ServiceProcess) -> None:
    # a client of the service that asks an instance nobody runs, retrying twice (idempotent)
    where = sdk_service.zenoh_endpoint
    with (
        sdk.ZenohClient([where], instance="nobody", wait=0, retries=2, timeout=1.0) as z,
        pytest.raises(sdk.NoServiceError) as info,
    ):
        z.limits()
    err = info.value
    assert err.endpoints == [where] and err.keys == ["springline/v1/instances/nobody/limits"] * 3
    assert err.waited >= z.backoff * 3  # two backoffs, 0.1 s then 0.2 s
    text = str(err)
    assert f"over zenoh {where}" in text and "3 queries (up to 1 s each)" in text
    assert f"in {err.waited:.2f} s" in text


def test_skills_and_published_demonstrations(zclient: sdk.ZenohClient, problem: dict) -> None:
    demo = problem["demonstrations"][0]
    skill = zclient.create_skill("z", [demo], defaults={"nodes": 30})
    zclient.publish_demonstration(skill.id, demo["points"])
    deadline = time.monotonic() + 20
    while len(zclient.get_skill(skill.id).demonstrations) < 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert len(zclient.get_skill(skill.id).demonstrations) == 2
    stored = zclient.reproduce_skill(skill.id, constraints=problem["constraints"])
    assert zclient.list_reproductions(skill.id).items[0].id == stored.id
    assert zclient.get_reproduction(skill.id, stored.id).id == stored.id
    assert skill.id in {s.id for s in zclient.iter_skills()}
    zclient.delete_skill(skill.id)
    with pytest.raises(sdk.NotFoundError):
        zclient.get_skill(skill.id)


def test_subscribe_status(sdk_service: ServiceProcess) -> None:
    received: list[dict[str, Any]] = []
    got = threading.Event()

    def on_status(status: dict[str, Any]) -> None:
        received.append(status)
        if len(received) >= 3:
            got.set()

    # A robot process listening on its own endpoint; the client connects to it and the service.
    port = free_port()
    cfg = sdk._zenoh.client_config([], listen=[f"tcp/127.0.0.1:{port}"])
    cfg.insert_json5("connect/endpoints", "[]")
    with (
        zenoh.open(cfg) as robot,
        sdk.ZenohClient([sdk_service.zenoh_endpoint, f"tcp/127.0.0.1:{port}"], wait=0) as z,
        z.subscribe_status("jaco2", on_status),
    ):
        message = {"stamp": 1.0, "execution": "e-1", "state": "running", "progress": 0.5}
        deadline = time.monotonic() + 20
        while not got.is_set() and time.monotonic() < deadline:
            robot.put("springline/v1/robots/jaco2/status", json.dumps(message))
            got.wait(0.05)
    assert received and received[0]["state"] == "running"


def test_connect_error() -> None:
    # nothing listens there: a client gives up after its connect timeout (default 10 s)
    with pytest.raises(sdk.ConnectError):
        sdk.ZenohClient(["tcp/127.0.0.1:9"], mode="client", wait=0, connect_timeout=0.5)
