"""The operator's commands against a real service: `skills ...` and `health`, over HTTP and
zenoh, with their JSON output and exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from service_support import ServiceProcess, free_port, sample_problem
from support.pg import drop_database, fresh_database

from springline.schemas.errors import EXIT_FAILED, EXIT_INVALID, EXIT_NOT_READY, EXIT_UNREACHABLE

ROOT = Path(__file__).resolve().parents[2]


def springline(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    """The command in a subprocess, as an operator runs it."""
    return subprocess.run(
        [sys.executable, "-m", "springline.cli", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=240,
        cwd=ROOT,
    )


def _ok(done: subprocess.CompletedProcess[str]) -> object:
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.parametrize("transport", ["http", "zenoh"])
def test_skills_lifecycle(cli_service: ServiceProcess, tmp_path: Path, transport: str) -> None:
    where = (
        ["--url", cli_service.url]
        if transport == "http"
        else ["--connect", cli_service.zenoh_endpoint]
    )
    problem = sample_problem(20)
    skill_file = tmp_path / "skill.json"
    skill_file.write_text(
        json.dumps({"demonstrations": problem["demonstrations"], "defaults": {"nodes": 20}})
    )
    created = _ok(springline("skills", "create", str(skill_file), "--name", transport, *where))
    assert created["name"] == transport and len(created["demonstrations"]) == 1
    skill_id = created["id"]

    listed = _ok(springline("skills", "list", "--all", *where))
    assert skill_id in {s["id"] for s in listed}
    assert _ok(springline("skills", "get", skill_id, *where))["defaults"] == {"nodes": 20}

    params = json.dumps({"constraints": problem["constraints"]})
    stored = _ok(
        springline("skills", "reproduce", skill_id, "-", "--idempotency-key", "k1", *where,
                   stdin=params)
    )  # fmt: skip
    assert stored["skill_id"] == skill_id and len(stored["result"]["reproduction"]) == 20
    again = _ok(
        springline("skills", "reproduce", skill_id, "-", "--idempotency-key", "k1", *where,
                   stdin=params)
    )  # fmt: skip
    assert again["id"] == stored["id"], "the same key stores once"

    assert _ok(springline("skills", "delete", skill_id, *where)) == {"deleted": skill_id}
    gone = springline("skills", "get", skill_id, *where)
    assert gone.returncode == EXIT_FAILED
    assert json.loads(gone.stderr)["status"] == 404


def test_skills_refusals(cli_service: ServiceProcess, tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"name": "x", "demonstrations": []}))
    done = springline("skills", "create", str(bad), "--url", cli_service.url)
    assert done.returncode == EXIT_INVALID
    assert json.loads(done.stderr)["errors"][0]["loc"][0] == "demonstrations"
    missing = springline("skills", "create", str(tmp_path / "none.json"), "--url", cli_service.url)
    assert missing.returncode == EXIT_INVALID and "none.json" in missing.stderr


def test_health_over_http_and_zenoh(cli_service: ServiceProcess) -> None:
    over_http = _ok(springline("health", "--ready", "--url", cli_service.url))
    over_zenoh = _ok(springline("health", "--connect", cli_service.zenoh_endpoint))
    assert over_http["ready"] and over_http["instance"] == over_zenoh["instance"]
    every = _ok(springline("health", "--all", "--connect", cli_service.zenoh_endpoint))
    assert [s["instance"] for s in every] == [over_http["instance"]]


def test_health_ready_checks_the_store_over_http_and_zenoh() -> None:
    # a service on its own PostgreSQL database, which is then dropped under it
    with fresh_database("sl_ready") as store, ServiceProcess(workers=1, store=store) as svc:
        http, zenoh = ["--url", svc.url], ["--connect", svc.zenoh_endpoint]
        for where in (http, zenoh):
            assert _ok(springline("health", "--ready", *where))["ready"] is True
        drop_database(store.rpartition("/")[2])
        for where in (http, zenoh):
            done = springline("health", "--ready", *where)
            assert done.returncode == EXIT_NOT_READY, (where, done.stdout, done.stderr)
            state = json.loads(done.stdout)
            assert state["ready"] is False and state["status"] == "starting", state
        alive = _ok(springline("health", *zenoh))  # liveness does not ask the store
        assert alive["ready"] is True


def test_no_service(cli_service: ServiceProcess) -> None:
    nobody = f"http://127.0.0.1:{free_port()}"
    done = springline("health", "--url", nobody)
    assert done.returncode == EXIT_UNREACHABLE
    assert done.stderr.count("\n") == 1 and nobody in done.stderr
    dead = f"tcp/127.0.0.1:{free_port()}"  # no zenoh there: a client gives up at --timeout
    done = springline("health", "--connect", dead, "--timeout", "1")
    assert done.returncode == EXIT_UNREACHABLE
    assert done.stderr.count("\n") == 1 and dead in done.stderr
    mixed = springline("health", "--all", "--url", cli_service.url, "--url", nobody)
    assert mixed.returncode == EXIT_UNREACHABLE
    assert [("error" in s) for s in json.loads(mixed.stdout)] == [False, True]


def test_version() -> None:
    from importlib.metadata import version

    for args in (["--version"], ["version"]):
        done = springline(*args)
        assert done.returncode == 0 and done.stdout.strip() == version("springline")
