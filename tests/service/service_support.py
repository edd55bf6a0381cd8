"""Helpers to run a real service in its own process (the service and SDK tests, benchmarks).

with ServiceProcess(store="sqlite:///tmp/s.db") as svc:
    httpx.get(svc.url + "/healthz")
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: bench/ imports us too
from support.net import free_port as free_port


def interleaved_p50s(
    blocks: dict[str, Callable[[], object]], rounds: int, per_round: int
) -> dict[str, list[float]]:
    """Each block's p50 (ms) per round: `per_round` calls of every block in turn, the order
    turning every round, so that a machine's slow and fast phases (seconds to minutes on a
    shared VM) fall on every block alike; compare blocks round by round."""
    p50s: dict[str, list[float]] = {name: [] for name in blocks}
    for r in range(rounds):
        for name in list(blocks) if r % 2 == 0 else list(blocks)[::-1]:
            call = blocks[name]
            times = []
            for _ in range(per_round):
                t = time.perf_counter()
                call()
                times.append(time.perf_counter() - t)
            p50s[name].append(1e3 * statistics.median(times))
    return p50s


class ServiceProcess:
    """`python -m springline.service` on free loopback ports, ready when the block starts.

    Keyword arguments are settings (`workers=2`, `token="t"`, `time_limit=1.0`, ...), passed as
    SPRINGLINE_* environment variables.
    """

    command = (sys.executable, "-m", "springline.service")
    """The process to run (a subclass may run `springline serve` instead)."""

    def __init__(
        self, *, startup_timeout: float = 60.0, every_worker: bool = True, **settings: Any
    ) -> None:
        self.port = settings.pop("port", None) or free_port()
        self.zenoh_port = settings.pop("zenoh_port", None) or free_port()
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if "store" not in settings:
            self._tmp = tempfile.TemporaryDirectory(prefix="springline-")
            settings["store"] = f"sqlite:///{Path(self._tmp.name) / 'store.db'}"
        settings.setdefault("zenoh_listen", f'["tcp/127.0.0.1:{self.zenoh_port}"]')
        settings.setdefault("log_level", "warning")
        self.settings = settings
        self.startup_timeout = startup_timeout
        self.every_worker = every_worker
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        """The HTTP base URL."""
        return f"http://127.0.0.1:{self.port}"

    @property
    def zenoh_endpoint(self) -> str:
        """The zenoh endpoint the service listens on."""
        return f"tcp/127.0.0.1:{self.zenoh_port}"

    @property
    def store(self) -> str:
        """The store URL."""
        return str(self.settings["store"])

    def env(self) -> dict[str, str]:
        """The environment of the service process."""
        env = {k: v for k, v in os.environ.items() if not k.startswith("SPRINGLINE_")}
        env.update({f"SPRINGLINE_{k.upper()}": str(v) for k, v in self.settings.items()})
        env["SPRINGLINE_PORT"] = str(self.port)
        env["SPRINGLINE_HOST"] = str(self.settings.get("host", "127.0.0.1"))
        return env

    def start(self) -> ServiceProcess:
        """Start the process and wait for `/readyz` (ready once one worker is warm), then,
        with `every_worker`, until every worker is up (`pool.up`), as the tests expect."""
        self.proc = subprocess.Popen(list(self.command), env=self.env(), start_new_session=True)
        deadline = time.monotonic() + self.startup_timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"service exited with {self.proc.returncode} during startup")
            try:
                ready = httpx.get(self.url + "/readyz", timeout=1.0)
                if ready.status_code == 200:
                    pool = ready.json().get("pool") or {}
                    if not self.every_worker or pool.get("up", 0) >= pool.get("workers", 0):
                        return self
            except httpx.HTTPError:
                pass
            time.sleep(0.05)
        self.stop()
        raise RuntimeError("service did not become ready")

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 15.0) -> int | None:
        """Stop the process (SIGTERM, then SIGKILL); its exit status."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=timeout)
        code = self.proc.returncode
        self.proc = None
        return code

    def kill(self) -> None:
        """SIGKILL the service and every process it started (no shutdown of any kind)."""
        if self.proc is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=15)
        self.proc = None

    def __enter__(self) -> ServiceProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
        if self._tmp is not None:
            self._tmp.cleanup()


def sample_problem(
    nodes: int = 100, dim: int = 3, *, obstacles: bool = True, confidence: bool = True
) -> dict[str, Any]:
    """A feasible problem: one smooth demonstration of `nodes` samples, pinned ends, a via
    point, and (when `obstacles`) a sphere and a box beside the path; `confidence` as in the
    Problem (false skips the u_upper re-solves)."""
    pts = []
    for i in range(nodes):
        t = i / (nodes - 1)
        row = [t, 0.2 * math.sin(math.pi * t), 0.1 * t] + [0.0] * max(0, dim - 3)
        pts.append(row[:dim])
    mid = nodes // 2
    via = list(pts[mid])
    if dim > 1:
        via[1] += 0.05
    problem: dict[str, Any] = {
        "demonstrations": [{"points": pts}],
        "nodes": nodes,
        "confidence": confidence,
        "constraints": [
            {"id": "start", "node": 0, "center": pts[0]},
            {"id": "via", "node": mid, "center": via, "radius": 0.01},
            {"id": "goal", "node": -1, "center": pts[-1]},
        ],
    }
    if obstacles and dim >= 2:
        pad = [0.0] * (dim - 2)
        problem["obstacles"] = [
            {"id": "ball", "kind": "sphere", "center": [0.3, 0.25, *pad], "radius": 0.05},
            {"id": "box", "kind": "box", "min": [0.6, -0.2, *[-1.0] * (dim - 2)],
             "max": [0.7, 0.05, *[1.0] * (dim - 2)]},
        ]  # fmt: skip
        problem["obstacle_dims"] = [0, 1]
    return problem


def peer_config(endpoint: str) -> Any:
    """A hermetic zenoh peer config connecting to `endpoint` only (no scouting, no listening)."""
    import json

    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    cfg.insert_json5("listen/endpoints", "[]")
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    return cfg


def open_session(svc: ServiceProcess) -> Any:
    """A zenoh session connected to `svc`, once the service's liveliness token is seen."""
    import zenoh

    s = zenoh.open(peer_config(svc.zenoh_endpoint))
    deadline = time.monotonic() + 20
    while not list(s.liveliness().get("springline/v1/alive/service/*", timeout=1)):
        if time.monotonic() > deadline:
            s.close()
            raise RuntimeError("the service's zenoh front end did not appear")
        time.sleep(0.05)
    return s


def metric(url: str, name: str, **labels: str) -> float:
    """The value of one Prometheus sample of the service at `url` (0 when absent)."""
    want = ",".join(f'{k}="{v}"' for k, v in labels.items())
    prefix = f"{name}{{{want}}}" if labels else name
    for line in httpx.get(url + "/metrics", timeout=30).text.splitlines():
        if line.startswith(prefix + " ") or (labels and line.startswith(prefix)):
            return float(line.rsplit(" ", 1)[1])
    return 0.0
