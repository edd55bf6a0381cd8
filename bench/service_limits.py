"""Service limits benchmark (issue 14): /healthz latency under the attacks the limits answer,
and the memory the front end and the workers keep after them.

    uv run python bench/service_limits.py                 # every scenario (about 3 minutes)
    uv run python bench/service_limits.py --seconds 10 --json out.json

Scenarios, each against one real service (2 workers, SQLite) on loopback:

- idle: /healthz alone (the baseline of every ratio printed);
- skills-rest: two clients creating skills of the maximum size (100 demonstrations, 200,000
  points, ~12 MB of JSON) over REST, back to back;
- skills-zenoh: the same skills created over zenoh;
- idle-sockets: 3 x `limit_concurrency` connections opened and left silent;
- abandoned: clients sending heavy solves and leaving after 0.2 s.

/healthz is probed from a separate process (so the load generator's GIL is not in the
figure), one request every 20 ms on one keep-alive connection (a new one when the service
closes it). Memory: the front end's and each worker's resident size after warm-up and after
each scenario, and a worker's size after one large solve (10,000 nodes, 200 samples).
Last, what zenoh keeps by itself: a bare queryable process (no service code; the front
end's allocator policy, `memory.keep_heap_warm`) answering the same skill documents from
two clients, its resident size before and after (trimmed).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "service"))
from service_support import ServiceProcess, free_port, open_session, peer_config, sample_problem

_PROBE = """
import http.client, json, sys, time
host, port, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
out = []
conn = None
deadline = time.monotonic() + seconds
while time.monotonic() < deadline:
    t0 = time.perf_counter()
    try:
        if conn is None:
            conn = http.client.HTTPConnection(host, port, timeout=30)
        conn.request("GET", "/healthz")
        conn.getresponse().read()
        out.append(time.perf_counter() - t0)
    except (OSError, http.client.HTTPException):
        conn = None
        out.append(time.perf_counter() - t0)
    time.sleep(0.02)
print(json.dumps(out))
"""


_BARE = """
import json, sys, time, zenoh
from springline.service.memory import keep_heap_warm, rss_mib, trim
keep_heap_warm()
cfg = zenoh.Config()
cfg.insert_json5("mode", '"peer"')
cfg.insert_json5("scouting/multicast/enabled", "false")
cfg.insert_json5("scouting/gossip/enabled", "false")
cfg.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
cfg.insert_json5("transport/link/rx/max_message_size", str(2 * 16 * 2**20 + 65536))
s = zenoh.open(cfg)
def on_query(q):
    body = q.payload.to_bytes()
    q.reply(q.key_expr, body)
    q.drop()
qa = s.declare_queryable("bare/skills", on_query, complete=True)
time.sleep(0.5)
trim()
print(rss_mib(), flush=True)
sys.stdin.readline()
time.sleep(1.0)
trim()
print(rss_mib(), flush=True)
qa.undeclare()
s.close()
"""


def bare_zenoh(skill: bytes, count: int) -> dict[str, float]:
    """What zenoh keeps by itself: a bare queryable process answering `count` skill documents
    (echoed) from two clients; its resident size before and after, trimmed (MiB)."""
    import zenoh

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-c", _BARE, endpoint],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdin is not None and proc.stdout is not None
    before = float(proc.stdout.readline())
    session = zenoh.open(peer_config(endpoint))
    try:
        time.sleep(1.0)

        def create() -> None:
            (reply,) = list(session.get("bare/skills", payload=skill, timeout=120))
            assert reply.ok is not None

        with ThreadPoolExecutor(2) as ex:
            list(ex.map(lambda _: create(), range(count)))
    finally:
        session.close()
    proc.stdin.write("\n")
    proc.stdin.flush()
    after = float(proc.stdout.readline())
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
    return {"before_mib": before, "after_mib": after}


def pct(values: list[float], q: float) -> float:
    """The q-th percentile (0..100) of `values`."""
    ordered = sorted(values)
    k = max(0, min(len(ordered) - 1, round(q / 100 * (len(ordered) - 1))))
    return ordered[k]


def probe(port: int, seconds: float) -> subprocess.Popen[str]:
    """Start the /healthz probe process for `seconds`."""
    return subprocess.Popen(
        [sys.executable, "-c", _PROBE, "127.0.0.1", str(port), str(seconds)],
        stdout=subprocess.PIPE,
        text=True,
    )


def latencies(proc: subprocess.Popen[str]) -> dict[str, float]:
    """p50, p99 and max (ms) of what the probe measured."""
    out, _ = proc.communicate(timeout=600)
    ms = [1e3 * t for t in json.loads(out)]
    return {"n": len(ms), "p50_ms": pct(ms, 50), "p99_ms": pct(ms, 99), "max_ms": max(ms)}


def rss_mib(pid: int) -> float:
    """Resident memory of one process, MiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def workers_of(pid: int) -> list[int]:
    """The solver workers of a service: the fork server's children (the service's grandchildren)."""

    def children(p: int) -> list[int]:  # of any thread (the pool starts the fork server)
        found = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == p:
                found.append(int(stat.parent.name))
        return found

    found = []
    for child in children(pid):
        cmd = Path(f"/proc/{child}/cmdline").read_bytes()
        if b"forkserver" in cmd:
            found += children(child)
    return found


def memory(pid: int) -> dict[str, float]:
    """The front end's and the workers' resident sizes (MiB)."""
    workers = [rss_mib(w) for w in workers_of(pid)]
    return {"front_end_mib": rss_mib(pid), "worker_max_mib": max(workers, default=0.0)}


def max_skill() -> bytes:
    """A skill of the maximum size: 100 demonstrations of 2,000 3-D points (200,000 points)."""
    demos = []
    for k in range(100):
        pts = [[i / 1999, 0.2 * (i / 1999) * (1 - i / 1999) + 1e-4 * k, 0.0] for i in range(2000)]
        demos.append({"points": pts})
    return json.dumps({"name": "max", "demonstrations": demos, "defaults": {"nodes": 50}}).encode()


def run_while(stop: threading.Event, clients: int, call: Callable[[], None]) -> threading.Thread:
    """Run `call` from `clients` threads until `stop` is set (in a background thread)."""

    def loop() -> None:
        while not stop.is_set():
            call()

    def all_of() -> None:
        with ThreadPoolExecutor(clients) as ex:
            for _ in range(clients):
                ex.submit(loop)

    t = threading.Thread(target=all_of, daemon=True)
    t.start()
    return t


def scenario(
    svc: ServiceProcess, name: str, seconds: float, start: Callable[[threading.Event], Any]
) -> dict[str, Any]:
    """Probe /healthz for `seconds` while `start(stop)` loads the service; memory after."""
    stop = threading.Event()
    p = probe(svc.port, seconds)
    handle = start(stop)
    figures = latencies(p)
    stop.set()
    if isinstance(handle, threading.Thread):
        handle.join(timeout=120)
    elif callable(handle):
        handle()
    time.sleep(1.0)
    assert svc.proc is not None
    return {"scenario": name, **figures, **memory(svc.proc.pid)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="Seconds per scenario.")
    parser.add_argument("--json", type=Path, help="Write the report here too.")
    args = parser.parse_args()
    seconds = args.seconds
    limit = 64
    skill = max_skill()
    heavy = json.dumps(
        {"problem": sample_problem(3000), "constraint": "via", "samples": 1000}
    ).encode()
    rows: list[dict[str, Any]] = []
    with ServiceProcess(workers=2, limit_concurrency=limit, max_queue=8) as svc:
        assert svc.proc is not None
        pid = svc.proc.pid
        small = sample_problem(100)
        for _ in range(20):  # warm-up
            httpx.post(svc.url + "/v1/reproduce", json=small, timeout=60)
        warm = memory(pid)
        print(f"skill document: {len(skill) / 1e6:.1f} MB; warm {warm}", flush=True)
        rows.append(scenario(svc, "idle", seconds, lambda stop: None))

        def rest_skills(stop: threading.Event) -> threading.Thread:
            client = httpx.Client(base_url=svc.url, timeout=120)

            def create() -> None:
                r = client.post("/v1/skills", content=skill)
                assert r.status_code == 201, r.text[:300]

            return run_while(stop, 2, create)

        rows.append(scenario(svc, "skills-rest", seconds, rest_skills))

        session = open_session(svc)

        def zenoh_skills(stop: threading.Event) -> threading.Thread:
            def create() -> None:
                (reply,) = list(session.get("springline/v1/skills", payload=skill, timeout=120))
                assert reply.ok is not None

            return run_while(stop, 2, create)

        rows.append(scenario(svc, "skills-zenoh", seconds, zenoh_skills))
        session.close()

        def idle_sockets(stop: threading.Event) -> Callable[[], None]:
            socks = []
            for _ in range(3 * limit):
                with contextlib.suppress(OSError):
                    socks.append(socket.create_connection(("127.0.0.1", svc.port), timeout=5))

            def close() -> None:
                for s in socks:
                    s.close()

            return close

        rows.append(scenario(svc, "idle-sockets", seconds, idle_sockets))

        def abandoned(stop: threading.Event) -> threading.Thread:
            request = (
                b"POST /v1/sensitivity HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                + f"Content-Length: {len(heavy)}\r\n\r\n".encode()
                + heavy
            )

            def send_and_leave() -> None:
                with socket.create_connection(("127.0.0.1", svc.port), timeout=30) as s:
                    s.sendall(request)
                    time.sleep(0.2)

            return run_while(stop, 4, send_and_leave)

        rows.append(scenario(svc, "abandoned", seconds, abandoned))

        # one large solve: what a worker keeps afterwards
        before = max(rss_mib(w) for w in workers_of(pid))
        big = {"problem": sample_problem(10_000), "constraint": "via", "samples": 200}
        r = httpx.post(svc.url + "/v1/sensitivity", json=big, timeout=300)
        time.sleep(0.5)
        after = max(rss_mib(w) for w in workers_of(pid))
        large = {"status": r.status_code, "worker_before_mib": before, "worker_after_mib": after}

    bare = bare_zenoh(skill, 20)
    base = rows[0]["p99_ms"]
    print()
    print(f"{'scenario':14} {'n':>5} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'p99/idle':>9} "
          f"{'front MiB':>10} {'worker MiB':>11}")  # fmt: skip
    for row in rows:
        print(
            f"{row['scenario']:14} {row['n']:5d} {row['p50_ms']:8.2f} {row['p99_ms']:8.2f} "
            f"{row['max_ms']:8.1f} {row['p99_ms'] / base:9.2f} {row['front_end_mib']:10.1f} "
            f"{row['worker_max_mib']:11.1f}"
        )
    print(
        f"\nwarm-up: front end {warm['front_end_mib']:.1f} MiB, worker {warm['worker_max_mib']:.1f}"
        f" MiB; after every scenario: front end {rows[-1]['front_end_mib']:.1f} MiB "
        f"({rows[-1]['front_end_mib'] / warm['front_end_mib'] - 1:+.0%})"
    )
    print(
        f"one large solve ({large['status']}): worker {large['worker_before_mib']:.1f} -> "
        f"{large['worker_after_mib']:.1f} MiB"
    )
    print(
        f"zenoh alone (a bare queryable, 20 skill documents): {bare['before_mib']:.1f} -> "
        f"{bare['after_mib']:.1f} MiB ({bare['after_mib'] - bare['before_mib']:+.1f})"
    )
    if args.json:
        report = {"warm": warm, "scenarios": rows, "large_solve": large, "bare_zenoh": bare}
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
