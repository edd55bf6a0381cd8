"""Helpers of the robot-side tests: recordings, ports, processes, a recorder of messages."""

from __future__ import annotations

import contextlib
import functools
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.net import endpoint as endpoint
from support.net import free_port as free_port

REPO = Path(__file__).resolve().parents[2]
RECORDINGS = ("jaco_box_pushing.h5", "jaco_box_reaching.h5")
STARTUP_TIMEOUT = 90.0
"""Seconds allowed for a process to come up (imports on a loaded 2-core machine)."""


@dataclass(frozen=True)
class Recording:
    """One Jaco2 recording: joint angles (n, 7), tool positions (n, 3)."""

    name: str
    joints: np.ndarray
    positions: np.ndarray


def read_recording(path: Path) -> Recording:
    """Read a recording in place with h5py."""
    import h5py

    with h5py.File(path, "r") as f:
        return Recording(
            path.name,
            np.array(f["joint_state_info/joint_positions"]),
            np.array(f["cartesian_info/positions"]),
        )


def springline(*args: str) -> list[str]:
    """The command line that runs `springline ARGS` with this interpreter."""
    return [sys.executable, "-c", "from springline.cli.main import app; app()", *args]


def wait_for(predicate: Callable[[], Any], timeout: float, what: str, poll: float = 0.02) -> Any:
    """Poll `predicate` until it returns something truthy; fail the test after `timeout`."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(poll)


class Recorder:
    """Everything the robot side publishes, as parsed JSON with the monotonic arrival time."""

    TOPICS = ("joint_state", "joint_command", "status", "refusals")

    def __init__(self, session: Any, robot: str) -> None:
        self.lock = threading.Lock()
        self.messages: dict[str, list[tuple[float, dict]]] = {t: [] for t in self.TOPICS}
        self.subs = [
            session.declare_subscriber(f"springline/v1/robots/{robot}/{t}", self._callback(t))
            for t in self.TOPICS
        ]

    def _callback(self, topic: str) -> Callable[[Any], None]:
        def on_sample(sample: Any) -> None:
            msg = json.loads(sample.payload.to_bytes())
            with self.lock:
                self.messages[topic].append((time.monotonic(), msg))

        return on_sample

    def get(self, topic: str, since: float = 0.0) -> list[dict]:
        """Messages of `topic` that arrived at or after monotonic time `since`."""
        with self.lock:
            return [m for t, m in self.messages[topic] if t >= since]

    def final_status(self, execution: str) -> dict | None:
        """The terminal status (done, stopped, fault) of `execution`, if it arrived."""
        for s in self.get("status"):
            if s.get("execution") == execution and s["state"] in ("done", "stopped", "fault"):
                return s
        return None


@dataclass
class Stack:
    """A bridge process, optionally a mock robot process, and a test session on loopback."""

    robot: str
    bridge_port: int
    session: Any
    recorder: Recorder
    processes: dict[str, subprocess.Popen] = field(default_factory=dict)
    logs: dict[str, Path] = field(default_factory=dict)

    def query(self, name: str, body: Any, timeout: float = 30.0) -> tuple[dict | None, dict | None]:
        """Query `springline/v1/robots/<robot>/<name>`: (reply JSON, None) or (None, problem)."""
        payload = body if isinstance(body, str) else json.dumps(body)
        key = f"springline/v1/robots/{self.robot}/{name}"
        for reply in self.session.get(key, payload=payload, timeout=timeout):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes()), None
            return None, json.loads(reply.err.payload.to_bytes())
        pytest.fail(f"no reply to {key}")

    def put(self, name: str, body: Any) -> None:
        """Publish on `springline/v1/robots/<robot>/<name>`."""
        self.session.put(f"springline/v1/robots/{self.robot}/{name}", json.dumps(body))

    def put_as_bridge(self, name: str, body: Any) -> None:
        """Publish like the bridge does: with this session's id as zenoh source info."""
        import zenoh

        pub = self.session.declare_publisher(f"springline/v1/robots/{self.robot}/{name}")
        try:
            pub.put(json.dumps(body), source_info=zenoh.SourceInfo(pub.id, 1))
        finally:
            pub.undeclare()

    @contextlib.contextmanager
    def announced(self, execution: str) -> Iterator[None]:
        """Stand in for the bridge: announce `execution` (running) to the mock robot, end it after.

        The mock robot then follows commands of `execution` sent with `put_as_bridge`.
        """
        self.put_as_bridge(
            "status", {"robot": self.robot, "execution": execution, "state": "running"}
        )
        time.sleep(0.05)
        try:
            yield
        finally:
            self.put_as_bridge(
                "status", {"robot": self.robot, "execution": execution, "state": "done"}
            )

    def alive(self) -> set[str]:
        """Liveliness tokens currently visible."""
        replies = self.session.liveliness().get("springline/v1/alive/**", timeout=1.0)
        return {str(r.ok.key_expr) for r in replies if r.ok is not None}

    def wait_done(self, execution: str, timeout: float = 120.0) -> dict:
        """The terminal status of `execution` (fails the test after `timeout`)."""
        return wait_for(
            lambda: self.recorder.final_status(execution), timeout, f"end of {execution}"
        )

    def log(self, name: str) -> str:
        """What process `name` wrote so far."""
        return self.logs[name].read_text(errors="replace")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


TEST_COMMAND_TIMEOUT = 0.3  # the mock robot's stop bound in tests (its default is 0.05 s)


def start_stack_factory(tmp_path: Path) -> tuple[Callable[..., Stack], Callable[[], None]]:
    """(start, cleanup): `start(...)` brings up a bridge (and a mock robot) on fresh ports."""
    from springline.bridge.zenoh_config import open_session

    started: list[Stack] = []

    def start(
        driver: str = "mock",
        mock: bool = True,
        mock_initial: np.ndarray | None = None,
        env: dict[str, str] | None = None,
        bridge_args: tuple[str, ...] = (),
        robot: str = "jaco2",
        command_timeout: float = TEST_COMMAND_TIMEOUT,
    ) -> Stack:
        bridge_port, test_port = free_port(), free_port()
        session = open_session([endpoint(test_port)], [endpoint(bridge_port)])
        stack = Stack(robot, bridge_port, session, Recorder(session, robot))
        started.append(stack)
        penv = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}

        def spawn(name: str, args: list[str]) -> None:
            log = tmp_path / f"{name}-{len(started)}.log"
            stack.logs[name] = log
            with log.open("w") as fh:
                stack.processes[name] = subprocess.Popen(
                    springline(*args), stdout=fh, stderr=subprocess.STDOUT, env=penv
                )

        spawn(
            "bridge",
            [
                "bridge",
                "--robot",
                robot,
                "--driver",
                driver,
                "--listen",
                endpoint(bridge_port),
                # a loaded CI machine (2 cores, servers in other tests' teardown) can stall a
                # process for tens of ms: the tests judge behaviour, not the default bounds
                *(() if "--watchdog" in bridge_args else ("--watchdog", "0.4")),
                *bridge_args,
            ],
        )
        wanted = {f"springline/v1/alive/bridge/{robot}"}
        if mock:
            args = ["mock-robot", "--robot", robot, "--listen", endpoint(free_port())]
            args += ["--command-timeout", str(command_timeout)]
            args += ["--connect", endpoint(bridge_port)]
            if mock_initial is not None:
                args += ["--initial", ",".join(f"{v:.12g}" for v in mock_initial)]
            spawn("mock", args)
            wanted.add(f"springline/v1/alive/robot/{robot}")

        def up() -> bool:
            for name, proc in stack.processes.items():
                if proc.poll() is not None:
                    pytest.fail(f"{name} exited with {proc.returncode}:\n{stack.log(name)}")
            have_state = not (mock or driver != "mock") or stack.recorder.get("joint_state")
            return wanted <= stack.alive() and bool(have_state)

        wait_for(up, STARTUP_TIMEOUT, "bridge and robot to come up", poll=0.2)
        return stack

    def cleanup() -> None:
        for stack in started:
            for proc in stack.processes.values():
                _stop(proc)
            for sub in stack.recorder.subs:
                sub.undeclare()
            stack.session.close()

    return start, cleanup


def wait_moving(stack: Stack, since: float, timeout: float = 30.0) -> None:
    """Wait until the arm reports motion (a joint moved by more than 5 mrad since `since`)."""

    def moved() -> bool:
        q = np.array([m["position"] for m in stack.recorder.get("joint_state", since)])
        return len(q) > 1 and float(np.ptp(q, axis=0).max()) > 0.005

    wait_for(moved, timeout, "the arm to move")


@functools.cache
def jaco2_limits() -> Any:
    """The Jaco2 model's joint limits (one model per test process)."""
    from springline.bridge.model import RobotModel

    return RobotModel("jaco2").limits


def assert_states_within_limits(states: list[dict]) -> None:
    """No received joint state breaks a position or velocity limit of the model."""
    lim = jaco2_limits()
    assert states, "no joint state received"
    q = np.array([s["position"] for s in states])
    v = np.array([s["velocity"] for s in states])
    assert np.all(q >= lim.lower) and np.all(q <= lim.upper), "a joint left its position limits"
    assert np.all(np.abs(v) <= lim.velocity * (1 + 1e-9)), "a joint exceeded its velocity limit"


@pytest.fixture(scope="module")
def module_stacks(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., Stack]]:
    """Like `start_stack`, shared by the tests of one module (started once, cleaned up after);
    a fixture for the conftests that import it (tests/bridge, tests/reliability)."""
    start, cleanup = start_stack_factory(tmp_path_factory.mktemp("stack"))
    try:
        yield start
    finally:
        cleanup()
