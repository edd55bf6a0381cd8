"""Helpers of the topology tests: Springline processes on loopback, a router, the compose file.

Every process is the real `springline` command in its own process; a router is `springline
router` (a zenoh router session) opened with a JSON5 file.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from support.net import endpoint as endpoint
from support.net import free_port as free_port

REPO = Path(__file__).resolve().parents[2]
DOCKER = REPO / "docker"
COMPOSE = DOCKER / "compose.yaml"
ROUTER_CONFIG = DOCKER / "zenoh" / "router.json5"
ALIVE = "springline/v1/alive"


def springline(*args: str) -> list[str]:
    """The command line that runs `springline ARGS` with this interpreter."""
    return [sys.executable, "-c", "from springline.cli.main import app; app()", *args]


def run_cli(
    *args: str, timeout: float = 120.0, stdin: str | None = None, env: dict | None = None
) -> subprocess.CompletedProcess:
    """Run `springline ARGS` to its end (`env` over this environment): its code and output."""
    return subprocess.run(
        springline(*args),
        input=stdin,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )


def wait_for(predicate: Callable[[], Any], timeout: float, what: str, poll: float = 0.1) -> Any:
    """Poll `predicate` until it returns something truthy; fail the test after `timeout`."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(poll)


def router_file(tmp: Path, gossip: bool) -> Path:
    """docker/zenoh/router.json5, or (gossip off) a copy with gossip scouting disabled."""
    if gossip:
        return ROUTER_CONFIG
    text = ROUTER_CONFIG.read_text().replace(
        "gossip: { enabled: true }", "gossip: { enabled: false }"
    )
    assert "gossip: { enabled: false }" in text, "router.json5 no longer sets gossip on one line"
    path = tmp / "router-no-gossip.json5"
    path.write_text(text)
    return path


def compose() -> dict[str, Any]:
    """docker/compose.yaml, parsed."""
    import yaml

    return yaml.safe_load(COMPOSE.read_text())


def localize(args: list[str], mapping: dict[str, str]) -> list[str]:
    """A compose command with its container addresses replaced (`mapping`: old -> new)."""
    return [mapping.get(a, a) for a in args]


@dataclass
class Processes:
    """Springline processes of one test module, each logging to its own file, all stopped by
    `stop()` (last started first)."""

    logs: Path
    env: dict[str, str] = field(default_factory=dict)
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)

    def spawn(self, name: str, *args: str) -> subprocess.Popen:
        """Start `springline ARGS` as `name`."""
        self.logs.mkdir(parents=True, exist_ok=True)
        log = (self.logs / f"{name}.log").open("w")
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **self.env}
        proc = subprocess.Popen(springline(*args), stdout=log, stderr=subprocess.STDOUT, env=env)
        log.close()
        self.procs[name] = proc
        return proc

    def log(self, name: str) -> str:
        """What `name` printed so far."""
        return (self.logs / f"{name}.log").read_text()

    def check(self) -> None:
        """Fail with its log when a process has exited."""
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                pytest.fail(f"{name} exited with {proc.returncode}:\n{self.log(name)[-3000:]}")

    def stop(self) -> None:
        """Terminate every process (kill what does not go within 10 s)."""
        for proc in reversed(list(self.procs.values())):
            if proc.poll() is None:
                proc.terminate()
        for proc in self.procs.values():
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def observer(connect: str):
    """A zenoh session of the tests: a client of `connect` (a router or a listening peer)."""
    from springline.bridge.zenoh_config import open_session

    return open_session([], [connect], "client")


def alive(session: Any) -> set[str]:
    """The liveliness tokens present: `service/<id>`, `bridge/<id>`, `robot/<id>`."""
    return {
        str(r.ok.key_expr).removeprefix(f"{ALIVE}/")
        for r in session.liveliness().get(f"{ALIVE}/**", timeout=1.0)
        if r.ok is not None
    }


def wait_alive(session: Any, names: set[str], procs: Processes, timeout: float = 90.0) -> None:
    """Wait until every token in `names` is present (failing early when a process exits)."""

    def up() -> bool:
        procs.check()
        return names <= alive(session)

    wait_for(up, timeout, f"{sorted(names)} alive", poll=0.3)


def wait_ready(url: str, procs: Processes, timeout: float = 90.0) -> None:
    """Wait until the service at `url` answers /readyz with 200."""
    import httpx

    def ready() -> bool:
        procs.check()
        try:
            return httpx.get(f"{url}/readyz", timeout=2.0).status_code == 200
        except httpx.HTTPError:
            return False

    wait_for(ready, timeout, f"{url}/readyz", poll=0.3)


def final_status(result: subprocess.CompletedProcess) -> dict:
    """The final Status `springline execute` printed on standard output."""
    lines = [line for line in result.stdout.splitlines() if line.strip()]
    assert lines, f"no status printed; stderr:\n{result.stderr}"
    return json.loads(lines[-1])


def problem(result: subprocess.CompletedProcess) -> dict:
    """The problem document a refused command printed on standard error (its last JSON line)."""
    for line in reversed(result.stderr.splitlines()):
        line = line.strip()
        if line.startswith("{"):
            return json.loads(line)
    raise AssertionError(f"no problem document on standard error:\n{result.stderr}")
