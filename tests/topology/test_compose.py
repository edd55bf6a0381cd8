"""docker/: the compose file and the Dockerfile, checked as files (images cannot be pulled here).

Every service is there with a pinned image and a healthcheck; every Springline command is one
the CLI accepts and is a zenoh client of the router; the router's configuration loads.
"""

from __future__ import annotations

import re
import tomllib
from importlib.metadata import version

import pytest
import typer
from topology_support import DOCKER, REPO, ROUTER_CONFIG, compose

from springline.cli.main import app
from springline.schemas.topology import resolve_mode

SPRINGLINE_SERVICES = ("service-a", "service-b", "bridge", "mock-robot")
SERVICES = ("zenoh", "postgres", *SPRINGLINE_SERVICES)
ROUTER = "tcp/zenoh:7447"
PINNED = re.compile(r"^[a-z0-9][a-z0-9._/-]*:\d+(\.\d+)+[\w.-]*$")
REGISTRY_HOST = re.compile(r"\b[a-z0-9-]+(\.[a-z0-9-]+)*\.(io|com|org|net|dev|cloud)\b", re.I)


class NoSuchCommand(typer.TyperException):
    """`parse` of a command the CLI does not have."""


def parse(args: list[str]) -> typer.Context:
    """Parse `springline ARGS` with the CLI's own parser (typer's click), running nothing: a
    TyperException (a usage error) for an unknown command or option or a bad value."""
    group = typer.main.get_command(app)
    parent = typer.Context(group, info_name="springline")
    command = group.get_command(parent, args[0])  # type: ignore[attr-defined]
    if command is None:
        raise NoSuchCommand(f"no such command {args[0]!r}")
    return command.make_context(args[0], list(args[1:]), parent=parent)


@pytest.fixture(scope="module")
def stack() -> dict:
    return compose()


def test_the_parser_refuses_what_the_cli_refuses() -> None:
    parse(["bridge", "--robot", "jaco2", "--driver", "mock"])
    with pytest.raises(typer.TyperException):
        parse(["bridge", "--no-such-option"])
    with pytest.raises(typer.TyperException):
        parse(["serve", "--port", "eighty"])
    with pytest.raises(typer.TyperException):
        parse(["no-such-command"])


def test_every_service_is_there_with_a_pinned_image_and_a_healthcheck(stack: dict) -> None:
    services = stack["services"]
    assert set(SERVICES) <= set(services)
    for name, service in services.items():
        image = service["image"]
        assert PINNED.match(image), f"{name}: image {image!r} is not pinned to a version"
        first = image.split("/")[0]
        assert "/" not in image or not ("." in first or ":" in first), f"{name}: {image!r} host"
        if "profiles" in service:  # a one-shot job (the demo), not a long-running service
            continue
        test = service["healthcheck"]["test"]
        assert test[0] in ("CMD", "CMD-SHELL") and len(test) > 1, f"{name}: no healthcheck"


def test_the_images_are_the_ones_the_project_uses(stack: dict) -> None:
    services = stack["services"]
    # the router is the zenoh release the Python sessions speak
    assert services["zenoh"]["image"] == f"eclipse/zenoh:{version('eclipse-zenoh')}"
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    for name in SPRINGLINE_SERVICES:
        assert services[name]["image"] == f"springline:{project}"
        assert services[name]["build"]["dockerfile"] == "docker/Dockerfile"


def test_every_springline_command_is_accepted_and_a_client_of_the_router(stack: dict) -> None:
    services = stack["services"]
    for name, service in services.items():
        if service.get("image", "").startswith("springline:"):
            command = [str(a) for a in service["command"]]
            ctx = parse(command)
            params = ctx.params
            assert params["connect"] == [ROUTER], f"{name} does not connect to the router"
            mode = resolve_mode(params.get("mode"), params.get("listen") or [], params["connect"])
            assert mode == "client", f"{name} would be a zenoh {mode}"
    for name in ("bridge", "mock-robot"):
        check = services[name]["healthcheck"]["test"]
        assert check[:2] == ["CMD", "springline"]
        ctx = parse(check[2:])
        assert ctx.params["connect"] == [ROUTER]


def test_the_services_share_one_postgresql_and_wait_for_it(stack: dict) -> None:
    services = stack["services"]
    stores = {services[n]["environment"]["SPRINGLINE_STORE"] for n in ("service-a", "service-b")}
    assert len(stores) == 1 and next(iter(stores)).startswith("postgresql://")
    assert "@postgres:5432/" in next(iter(stores))
    instances = {
        parse(services[n]["command"]).params["instance"] for n in ("service-a", "service-b")
    }
    assert len(instances) == 2
    for name in ("service-a", "service-b"):
        depends = services[name]["depends_on"]
        assert depends["postgres"]["condition"] == "service_healthy"
        assert depends["zenoh"]["condition"] == "service_healthy"


def test_volumes_are_named_and_declared(stack: dict) -> None:
    declared = set(stack["volumes"])
    used = set()
    for service in stack["services"].values():
        for volume in service.get("volumes", []):
            source = volume.split(":")[0]
            if not source.startswith((".", "/")):
                used.add(source)
    assert used and used <= declared
    assert "pgdata:/var/lib/postgresql/data" in stack["services"]["postgres"]["volumes"]


def test_the_router_configuration_loads_and_matches_the_compose_file(stack: dict) -> None:
    import json

    from springline.cli.topology import router_config

    cfg = router_config(ROUTER_CONFIG, None)
    assert json.loads(cfg.get_json("mode")) == "router"
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/0.0.0.0:7447"]
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    zenoh = stack["services"]["zenoh"]
    assert "./zenoh:/etc/zenoh:ro" in zenoh["volumes"]
    assert zenoh["command"][:2] == ["-c", f"/etc/zenoh/{ROUTER_CONFIG.name}"]
    parse(["router", "--config", str(ROUTER_CONFIG)])


def test_the_dockerfile_is_multi_stage_pinned_and_unprivileged() -> None:
    text = (DOCKER / "Dockerfile").read_text()
    args = dict(re.findall(r"^ARG (\w+)=(\S+)$", text, re.M))
    stages = re.findall(r"^FROM (\S+)", text, re.M)
    assert len(stages) >= 2, "not multi-stage"
    for image in stages:
        resolved = re.sub(r"\$\{(\w+)\}", lambda m: args[m.group(1)], image)
        assert PINNED.match(resolved), f"base image {resolved!r} is not pinned"
    assert re.search(r'pip install [^\n]*"uv==\$\{UV_VERSION\}"', text)
    assert re.fullmatch(r"\d+\.\d+\.\d+", args["UV_VERSION"])
    assert "uv sync --no-dev --no-editable" in text  # the workspace installed, not linked
    final = text[text.rindex("\nFROM ") :]
    users = re.findall(r"^USER (\S+)", final, re.M)
    assert users and users[-1].split(":")[0] not in ("root", "0")
    assert re.search(r"useradd[^\n]*--uid 10001", final)


def test_no_registry_host_is_written_in_docker_files() -> None:
    for path in [*DOCKER.rglob("*"), REPO / "docs" / "deploy.md"]:
        if path.is_file():
            found = REGISTRY_HOST.search(path.read_text())
            assert found is None, f"{path.relative_to(REPO)} names a host: {found.group(0)}"
