"""The shipped TLS + access-control configuration (docs/security/) with real zenoh sessions.

Throw-away certificates from the shipped `make-certs.sh`; a router opened with the shipped
`router.json5`; the bridge and the mock robot as processes with the shipped `bridge.json5` and
`robot.json5` (client mode, mutual TLS). Only the certificate paths and the endpoints are
changed for the test. Then: a session without a certificate of the authority is refused; an
execution runs; commands, states and resets from identities the policy does not allow never
reach the robot or the bridge (zenoh drops them); only an operator restarts after an estop.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from bridge_support import Recorder, Stack, _stop, free_port, springline, wait_for
from reliability_support import MODEL, arm_q, line

from springline.bridge.estop import RESET_KEY_ONLY_REFUSAL

SHIPPED = Path(__file__).resolve().parents[2] / "docs" / "security"
NAMES = ("router", "bridge", "robot", "service", "operator", "viewer")

pytestmark = pytest.mark.skipif(
    shutil.which("openssl") is None, reason="the shipped make-certs.sh needs the openssl tool"
)


def make_certs(where: Path, *names: str) -> Path:
    """Run the shipped script: a new authority and one certificate per name in `where`."""
    subprocess.run(["bash", str(SHIPPED / "make-certs.sh"), str(where), *names], check=True)
    return where


def localise(shipped: Path, certs: Path, out: Path, name: str | None = None) -> Path:
    """The shipped config with its certificate paths pointing at `certs` (and the identity
    `name` instead of the file's own, for the identities the policy knows but ships no file)."""
    text = shipped.read_text().replace("/etc/springline/tls/", f"{certs}/")
    if name is not None:
        text = text.replace(f"{shipped.stem}.pem", f"{name}.pem").replace(
            f"{shipped.stem}.key", f"{name}.key"
        )
    path = out / f"{name or shipped.stem}.json5"
    path.write_text(text)
    return path


def client(config: Path, endpoint: str) -> zenoh.Session:
    """A client session opened with `config`, connected to the router at `endpoint`."""
    cfg = zenoh.Config.from_file(str(config))
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    return zenoh.open(cfg)


class Secure:
    """The running deployment: router, bridge, mock robot, and the test's sessions."""

    def __init__(self, tmp: Path) -> None:
        self.certs = make_certs(tmp / "tls", *NAMES, "intruder")
        self.foreign = make_certs(tmp / "foreign", "bridge")  # another authority, same names
        self.cfg = tmp / "cfg"
        self.cfg.mkdir()
        port = free_port()
        self.endpoint = f"tls/localhost:{port}"
        router_cfg = zenoh.Config.from_file(
            str(localise(SHIPPED / "router.json5", self.certs, self.cfg))
        )
        router_cfg.insert_json5("listen/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
        self.router = zenoh.open(router_cfg)
        for who in ("bridge", "robot", "service", "operator"):
            localise(SHIPPED / f"{who}.json5", self.certs, self.cfg)
        localise(SHIPPED / "operator.json5", self.certs, self.cfg, "viewer")
        localise(SHIPPED / "operator.json5", self.certs, self.cfg, "intruder")
        self.processes: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        common = ["--robot", "jaco2", "--connect", self.endpoint, "--estop-reset-key-only"]
        # the bounds of the other robot-side tests (a loaded 2-core machine stalls processes)
        bridge = ["bridge", "--zenoh-config", str(self.cfg / "bridge.json5"), "--watchdog", "0.4"]
        self.spawn("bridge", [*bridge, *common], tmp)
        mock = ["mock-robot", "--zenoh-config", str(self.cfg / "robot.json5")]
        self.spawn("mock", [*mock, "--command-timeout", "0.3", *common], tmp)
        self.operator = client(self.cfg / "operator.json5", self.endpoint)
        self.viewer = client(self.cfg / "viewer.json5", self.endpoint)
        self.stack = Stack("jaco2", port, self.operator, Recorder(self.viewer, "jaco2"))
        self.stack.processes, self.stack.logs = self.processes, self.logs

        def up() -> bool:
            for name, proc in self.processes.items():
                if proc.poll() is not None:
                    pytest.fail(f"{name} exited:\n{self.logs[name].read_text()}")
            alive = self.stack.alive()
            ready = {"springline/v1/alive/bridge/jaco2", "springline/v1/alive/robot/jaco2"}
            return ready <= alive and bool(self.stack.recorder.get("joint_state"))

        wait_for(up, 60, "bridge and robot up behind the access-controlled router", poll=0.2)

    def spawn(self, name: str, args: list[str], tmp: Path) -> None:
        self.logs[name] = tmp / f"{name}.log"
        with self.logs[name].open("w") as fh:
            env = {**os.environ, "PYTHONUNBUFFERED": "1"}
            self.processes[name] = subprocess.Popen(
                springline(*args), stdout=fh, stderr=subprocess.STDOUT, env=env
            )

    def close(self) -> None:
        for proc in self.processes.values():
            _stop(proc)
        for sub in self.stack.recorder.subs:
            sub.undeclare()
        for session in (self.operator, self.viewer, self.router):
            session.close()


@pytest.fixture(scope="module")
def secure(tmp_path_factory: pytest.TempPathFactory):
    deployment = Secure(tmp_path_factory.mktemp("secure"))
    try:
        yield deployment
    finally:
        deployment.close()


def last_status(stack: Stack, since: float) -> dict | None:
    statuses = stack.recorder.get("status", since)
    return statuses[-1] if statuses else None


def test_a_session_without_a_certificate_of_the_authority_is_refused(secure: Secure) -> None:
    stranger = localise(SHIPPED / "bridge.json5", secure.foreign, secure.cfg, "stranger")
    stranger.write_text(stranger.read_text().replace("stranger.pem", "bridge.pem"))
    stranger.write_text(stranger.read_text().replace("stranger.key", "bridge.key"))
    with pytest.raises(zenoh.ZError):
        client(stranger, secure.endpoint)
    # no client certificate at all (server-side TLS only): refused too
    bare = secure.cfg / "bare.json5"
    bare.write_text(
        json.dumps(
            {
                "mode": "client",
                "scouting": {"multicast": {"enabled": False}},
                "transport": {
                    "link": {"tls": {"root_ca_certificate": str(secure.certs / "ca.pem")}}
                },
            }
        )
    )
    with pytest.raises(zenoh.ZError):
        client(bare, secure.endpoint)


def test_an_execution_runs_through_the_access_controlled_router(secure: Secure) -> None:
    stack = secure.stack
    q = arm_q(stack)
    plan, err = stack.query("execute", {"reproduction": line(q, 0.03, 10), "speed_scale": 0.5})
    assert err is None, err
    final = stack.wait_done(plan["execution"], timeout=60)
    assert final["state"] == "done", final
    np.testing.assert_allclose(arm_q(stack), plan["joint_path"][-1], atol=2e-3)


@pytest.mark.parametrize("who", ["viewer", "service", "intruder"])
def test_commands_and_states_of_other_identities_never_arrive(secure: Secure, who: str) -> None:
    from springline.schemas.robot import JointCommand, JointState

    stack = secure.stack
    q = arm_q(stack)
    since = time.monotonic()
    forger = client(secure.cfg / f"{who}.json5", secure.endpoint)
    try:
        time.sleep(0.3)
        v = np.zeros(7)
        v[0] = 0.6
        for n in range(30):
            command = JointCommand(
                stamp=time.time(),
                seq=10**6 + n,
                execution="forged",
                name=MODEL.joint_names,
                position=q.tolist(),
                velocity=v.tolist(),
            )
            forger.put("springline/v1/robots/jaco2/joint_command", command.model_dump_json())
            fake = JointState(
                stamp=1e12,
                seq=2**62,
                name=MODEL.joint_names,
                position=(q + 0.3).tolist(),
                velocity=[0.0] * 7,
            )
            forger.put("springline/v1/robots/jaco2/joint_state", fake.model_dump_json())
            time.sleep(0.01)
    finally:
        forger.close()
    time.sleep(0.3)
    # zenoh dropped them: the robot saw no command to refuse, the states are all the robot's
    assert stack.recorder.get("refusals", since) == []
    assert stack.recorder.get("joint_command", since) == []
    states = stack.recorder.get("joint_state", since)
    assert states and all(s["stamp"] < 1e11 for s in states)
    np.testing.assert_array_equal(arm_q(stack), q)
    plan, err = stack.query("plan", {"reproduction": line(q)})
    assert err is None, err
    np.testing.assert_allclose(plan["start_position"], q, atol=1e-9)


def test_anyone_stops_the_arm_and_only_an_operator_restarts_it(secure: Secure) -> None:
    stack = secure.stack
    since = time.monotonic()
    secure.viewer.put("springline/v1/robots/jaco2/estop", json.dumps({"source": "viewer"}))
    latched = wait_for(
        lambda: (s := last_status(stack, since)) and s.get("estop") and s, 10, "estop latched"
    )
    assert latched["message"] == "emergency stop latched"
    # a viewer's reset: on the reset key zenoh drops it; on the estop key the bridge refuses it
    since = time.monotonic()
    secure.viewer.put("springline/v1/robots/jaco2/estop/reset", "{}")
    secure.viewer.put("springline/v1/robots/jaco2/estop", json.dumps({"reset": True}))
    refused = wait_for(lambda: last_status(stack, since), 10, "the refused reset's status")
    assert refused["estop"] is True and refused["message"] == RESET_KEY_ONLY_REFUSAL
    time.sleep(0.5)
    assert all(s["estop"] for s in stack.recorder.get("status", since))
    q = arm_q(stack)
    _, err = stack.query("execute", {"reproduction": line(q, 0.02, 5)})
    assert err is not None and err["status"] == 409, err  # still latched: nothing moves
    assert "estop/reset" in err["detail"], err
    # the operator's reset, with the CLI and the shipped operator configuration
    done = subprocess.run(
        springline(
            "estop",
            "--reset",
            "--zenoh-config",
            str(secure.cfg / "operator.json5"),
            "--connect",
            secure.endpoint,
        ),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    status = json.loads(done.stdout)
    assert status["estop"] is False and status["message"] == "emergency stop reset"
    plan, err = stack.query("execute", {"reproduction": line(q, 0.02, 5), "speed_scale": 0.5})
    assert err is None, err
    assert stack.wait_done(plan["execution"], timeout=60)["state"] == "done"
