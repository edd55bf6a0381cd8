"""Service benchmark: POST /v1/reproduce and the zenoh query for a 3-D, N = 100 problem with
obstacle constraints, with 1, 8 and 32 concurrent clients, beside the engine's own time for the
same problem in the same run; /healthz latency while the pool is saturated; memory over many
requests.

    uv run python bench/service.py                 # default problem (confidence on)
    uv run python bench/service.py --no-confidence # the same without the u_upper re-solves
    uv run python bench/service.py --requests 200 --memory 2000 --json out.json

The clients run on the same machine as the service and share its cores; figures are what this
machine does, ratios are against the in-process engine measured here. HTTP is measured twice:
with a minimal keep-alive client (a socket sending one prebuilt request: the service's own
cost) and with httpx, the SDK's client, whose own Python-side cost per request (about 1 ms
here) shows as the difference.

The transport overhead at one client is measured apart: short blocks of in-process solves and
of single-client calls over each transport, alternating, so that the machine's phases (it runs
at different speeds for seconds to minutes) fall on both sides. The summary at the end prints
it, and the requests per second at 8 clients beside what the in-process engine does on every
core, both from this run.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import zenoh

from springline import engine
from springline.schemas import Problem
from springline.service.app import run_operation

# the service helpers live with the service tests
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "service"))
from service_support import ServiceProcess, interleaved_p50s, sample_problem


def pct(values: list[float], q: float) -> float:
    """The q-th percentile (0..100) of `values`."""
    ordered = sorted(values)
    k = max(0, min(len(ordered) - 1, round(q / 100 * (len(ordered) - 1))))
    return ordered[k]


def in_process(payload: bytes, repeats: int) -> dict[str, float]:
    """Engine alone (model in, model out) and the application layer (bytes in, bytes out)."""
    problem = Problem.model_validate_json(payload)
    engine.solve(problem)
    solve_times, app_times = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        engine.solve(problem)
        solve_times.append(time.perf_counter() - t)
        t = time.perf_counter()
        run_operation("reproduce", payload)
        app_times.append(time.perf_counter() - t)
    return {
        "engine_p50_ms": 1e3 * statistics.median(solve_times),
        "app_p50_ms": 1e3 * statistics.median(app_times),
    }


def interleaved_overhead(
    payload: bytes, callers: dict[str, Callable[[], int]], rounds: int, per_round: int
) -> dict[str, Any]:
    """One client's overhead over the in-process engine, measured in alternating short
    blocks (engine, application layer, each transport; the order turns every round) so
    that the machine's slow and fast phases, which last seconds to minutes here, fall on
    both sides alike. Per round: each transport's p50 minus the engine's p50 (and minus the
    application layer's); the figures are the medians over the rounds."""
    problem = Problem.model_validate_json(payload)

    def checked(name: str, call: Callable[[], int]) -> Callable[[], None]:
        def run() -> None:
            if call() != 200:
                raise RuntimeError(f"{name} failed during the overhead measurement")

        return run

    blocks: dict[str, Callable[[], object]] = {
        "engine": lambda: engine.solve(problem),
        "app": lambda: run_operation("reproduce", payload),
        **{name: checked(name, call) for name, call in callers.items()},
    }
    p50s = interleaved_p50s(blocks, rounds, per_round)
    out: dict[str, Any] = {
        "rounds": rounds,
        "per_round": per_round,
        "engine_p50_ms": statistics.median(p50s["engine"]),
        "app_p50_ms": statistics.median(p50s["app"]),
    }
    for name in callers:
        over = [a - b for a, b in zip(p50s[name], p50s["engine"], strict=True)]
        over_app = [a - b for a, b in zip(p50s[name], p50s["app"], strict=True)]
        out[name] = {
            "p50_ms": statistics.median(p50s[name]),
            "over_engine_ms": statistics.median(over),
            "over_engine_range_ms": [min(over), max(over)],
            "over_app_ms": statistics.median(over_app),
        }
    return out


def worker_seconds(url: str) -> tuple[float, float]:
    """(sum, count) of the service's own solve time for successful reproduce calls."""
    total = count = 0.0
    for line in httpx.get(url + "/metrics").text.splitlines():
        if 'operation="reproduce",status="200"' not in line:
            continue
        if line.startswith("springline_solve_seconds_sum"):
            total = float(line.rsplit(" ", 1)[1])
        elif line.startswith("springline_solve_seconds_count"):
            count = float(line.rsplit(" ", 1)[1])
    return total, count


def load(
    call: Callable[[], int], clients: int, requests: int, url: str | None = None
) -> dict[str, float]:
    """`requests` calls spread over `clients` threads: throughput, latency, errors; with `url`,
    also the mean time the workers spent solving and the mean overhead around it."""
    before = worker_seconds(url) if url else None
    latencies: list[float] = []
    errors = 0
    lock = threading.Lock()
    per_client = max(1, requests // clients)

    def worker() -> None:
        nonlocal errors
        for _ in range(per_client):
            t = time.perf_counter()
            status = call()
            dt = time.perf_counter() - t
            with lock:
                latencies.append(dt)
                errors += status != 200

    started = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        for f in [pool.submit(worker) for _ in range(clients)]:
            f.result()
    wall = time.perf_counter() - started
    row = {
        "clients": clients,
        "requests": len(latencies),
        "errors": errors,
        "rps": len(latencies) / wall,
        "p50_ms": 1e3 * pct(latencies, 50),
        "p99_ms": 1e3 * pct(latencies, 99),
    }
    if url and before:
        after = worker_seconds(url)
        solved = max(1.0, after[1] - before[1])
        row["worker_mean_ms"] = 1e3 * (after[0] - before[0]) / solved
        row["overhead_mean_ms"] = 1e3 * statistics.fmean(latencies) - row["worker_mean_ms"]
    return row


def http_raw_caller(url: str, payload: bytes) -> Callable[[], int]:
    """One keep-alive socket per thread sending the same prebuilt request and reading the
    answer by its Content-Length: the least a client can do (the stdlib's http.client
    spends about 0.5 ms per request of this machine's two cores parsing headers), so that
    the figures are the service's own."""
    local = threading.local()
    host, port = url.removeprefix("http://").split(":")
    request = (
        f"POST /v1/reproduce HTTP/1.1\r\nHost: {host}:{port}\r\n"
        f"Content-Type: application/json\r\nContent-Length: {len(payload)}\r\n\r\n"
    ).encode() + payload

    def call() -> int:
        sock = getattr(local, "sock", None)
        try:
            if sock is None:
                sock = local.sock = socket.create_connection((host, int(port)), timeout=120)
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                local.buf = b""
            sock.sendall(request)
            buf = local.buf
            while b"\r\n\r\n" not in buf:
                chunk = sock.recv(65536)
                if not chunk:
                    raise OSError("connection closed")
                buf += chunk
            head, _, rest = buf.partition(b"\r\n\r\n")
            status = int(head[9:12])
            length = 0
            for line in head.split(b"\r\n")[1:]:
                if line[:15].lower() == b"content-length:":
                    length = int(line[15:])
            while len(rest) < length:
                chunk = sock.recv(65536)
                if not chunk:
                    raise OSError("connection closed")
                rest += chunk
            local.buf = rest[length:]
            return status
        except (OSError, ValueError):
            if sock is not None:
                sock.close()
            local.sock = None
            return 599

    return call


def http_caller(url: str, payload: bytes) -> Callable[[], int]:
    """One httpx client per thread (the SDK's HTTP client), posting the same bytes."""
    local = threading.local()

    def call() -> int:
        client = getattr(local, "client", None)
        if client is None:
            client = local.client = httpx.Client(base_url=url, timeout=120)
        r = client.post(
            "/v1/reproduce", content=payload, headers={"content-type": "application/json"}
        )
        return r.status_code

    return call


def zenoh_caller(session: zenoh.Session, payload: bytes) -> Callable[[], int]:
    """Queries on springline/v1/reproduce over one shared session."""

    def call() -> int:
        for reply in session.get("springline/v1/reproduce", payload=payload, timeout=120):
            return 200 if reply.ok is not None else 500
        return 599

    return call


def rss_kib(pid: int) -> int:
    """Resident memory of a process and its children, in KiB."""
    total = 0
    pids = [pid]
    try:
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        pids += [int(c) for c in children]
        for c in list(pids[1:]):
            grand = Path(f"/proc/{c}/task/{c}/children").read_text().split()
            pids += [int(g) for g in grand]
    except OSError:
        pass
    for p in pids:
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
        except OSError:
            pass
    return total


def loop_lag(url: str) -> dict[str, float]:
    """The service's own event-loop lag over the whole run, from its /metrics histogram:
    timer samples, and how many ran more than 10 / 50 ms late (what /healthz would wait)."""
    buckets: dict[float, float] = {}
    for line in httpx.get(url + "/metrics").text.splitlines():
        if line.startswith("springline_event_loop_lag_seconds_bucket"):
            le = line.split('le="', 1)[1].split('"', 1)[0]
            buckets[float("inf") if le == "+Inf" else float(le)] = float(line.rsplit(" ", 1)[1])
    total = buckets.get(float("inf"), 0.0)
    return {
        "samples": total,
        "over_10ms": total - buckets.get(0.01, total),
        "over_50ms": total - buckets.get(0.05, total),
    }


_PROBE = """
import http.client, json, sys, time
host, port, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
conn = http.client.HTTPConnection(host, port, timeout=30)
out = []
deadline = time.monotonic() + seconds
while time.monotonic() < deadline:
    t0 = time.perf_counter()
    conn.request("GET", "/healthz")
    body = json.loads(conn.getresponse().read())
    out.append((time.perf_counter() - t0, body["pool"]["busy"] == body["pool"]["workers"]))
    time.sleep(0.02)
print(json.dumps(out))
"""


def healthz_under_load(url: str, payload: bytes, clients: int, seconds: float) -> dict[str, float]:
    """/healthz latency while `clients` keep every solver worker busy. The probe runs in a
    process of its own: in this one it would wait on the load threads' GIL and collector,
    which are not the service's latency."""
    stop = threading.Event()
    call = http_raw_caller(url, payload)

    def hammer() -> None:
        while not stop.is_set():
            call()

    threads = [threading.Thread(target=hammer, daemon=True) for _ in range(clients)]
    for t in threads:
        t.start()
    time.sleep(0.5)
    host, port = url.removeprefix("http://").split(":")
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, host, port, str(seconds)],
            capture_output=True,
            text=True,
            timeout=seconds + 60,
            check=True,
        )
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=120)
    samples = json.loads(done.stdout)
    latencies = [lat for lat, _ in samples]
    return {
        "samples": len(latencies),
        "saturated_fraction": sum(b for _, b in samples) / len(samples),
        "p50_ms": 1e3 * pct(latencies, 50),
        "p99_ms": 1e3 * pct(latencies, 99),
        "max_ms": 1e3 * max(latencies),
    }


def memory(url: str, pid: int, payload: bytes, requests: int) -> dict[str, float]:
    """Resident memory after warm-up and after `requests` more requests (8 clients)."""
    call = http_caller(url, payload)
    load(call, 8, max(500, requests // 10))
    before = rss_kib(pid)
    load(call, 8, requests)
    after = rss_kib(pid)
    return {
        "requests": requests,
        "rss_before_mib": before / 1024,
        "rss_after_mib": after / 1024,
        "growth": (after - before) / before,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--nodes", type=int, default=100)
    parser.add_argument("--confidence", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--requests", type=int, default=0, help="Per level (default: by speed).")
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 8, 32])
    parser.add_argument("--memory", type=int, default=10_000, help="Requests for the memory check.")
    parser.add_argument(
        "--rounds", type=int, default=15, help="Rounds of the interleaved overhead measurement."
    )
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument(
        "--client-nice",
        type=int,
        default=5,
        help="Niceness of this load generator (default: that of the solver workers), so that "
        "the clients, which would run elsewhere in production, do not outrank the solvers.",
    )
    args = parser.parse_args()
    if args.client_nice > 0:
        os.nice(args.client_nice)

    problem = sample_problem(args.nodes, confidence=args.confidence)
    payload = json.dumps(problem).encode()
    base = in_process(payload, 20)
    engine_ms = base["engine_p50_ms"]
    app_ms = base["app_p50_ms"]
    # Enough requests for stable percentiles, bounded to about 20 s per level.
    per_level = args.requests or max(64, min(2000, int(20_000 / max(engine_ms, 0.5))))
    cores = len(os.sched_getaffinity(0))
    report: dict[str, Any] = {
        "client_nice": args.client_nice,
        "problem": {"nodes": args.nodes, "dim": 3, "obstacles": 2, "confidence": args.confidence},
        "cores": cores,
        "in_process": base,
    }
    print(f"3-D N={args.nodes} with obstacles, confidence={args.confidence}, {cores} cores")
    print(f"in-process: engine p50 {engine_ms:.2f} ms, application layer p50 {app_ms:.2f} ms")

    with ServiceProcess(workers=cores, zenoh=True, max_queue=10_000) as svc:
        cfg = zenoh.Config()
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("listen/endpoints", "[]")
        cfg.insert_json5("connect/endpoints", json.dumps([svc.zenoh_endpoint]))
        with zenoh.open(cfg) as session:
            time.sleep(0.5)
            callers = {
                "http": http_raw_caller(svc.url, payload),
                "zenoh": zenoh_caller(session, payload),
                "http_httpx": http_caller(svc.url, payload),
            }
            for call in callers.values():
                load(call, 4, 40)  # warm-up
            report["overhead"] = interleaved_overhead(
                payload, {k: callers[k] for k in ("http", "zenoh")}, args.rounds, 40
            )
            for name, call in callers.items():
                rows = []
                for clients in args.clients:
                    row = load(call, clients, max(per_level, clients * 2), svc.url)
                    row["ratio_p50_vs_engine"] = row["p50_ms"] / engine_ms
                    rows.append(row)
                report[name] = rows
            report["healthz_saturated"] = healthz_under_load(svc.url, payload, 32, 5.0)
            report["loop_lag"] = loop_lag(svc.url)
            small = json.dumps(sample_problem(20, confidence=False)).encode()
            assert svc.proc is not None
            report["memory"] = memory(svc.url, svc.proc.pid, small, args.memory)

    after = in_process(payload, 20)
    report["in_process_after"] = after
    engine_ms = min(engine_ms, after["engine_p50_ms"])
    print(f"in-process again after the service runs: engine p50 {after['engine_p50_ms']:.2f} ms")
    titles = {
        "http": "http: POST /v1/reproduce (minimal keep-alive socket client)",
        "zenoh": "zenoh: springline/v1/reproduce (one shared session)",
        "http_httpx": "http through httpx (the SDK's client; its own cost included)",
    }
    for name, title in titles.items():
        print(f"\n{title}")
        print(
            f"{'clients':>8} {'req/s':>9} {'p50 ms':>9} {'p99 ms':>9} {'p50/eng':>8} "
            f"{'solve ms':>9} {'overhead':>9} {'errors':>7}"
        )
        for r in report[name]:
            r["ratio_p50_vs_engine"] = r["p50_ms"] / engine_ms
            print(
                f"{r['clients']:>8} {r['rps']:>9.1f} {r['p50_ms']:>9.2f} {r['p99_ms']:>9.2f} "
                f"{r['ratio_p50_vs_engine']:>8.2f} {r.get('worker_mean_ms', 0):>9.2f} "
                f"{r.get('overhead_mean_ms', 0):>9.2f} {r['errors']:>7}"
            )
    print(
        "\np50/eng: client p50 over the in-process engine p50 (best of the two measurements);"
        "\nsolve ms: mean time the service's workers spent per request (from its /metrics);"
        "\noverhead: mean client latency minus that (transport, queueing, validation, pipes)."
    )
    h = report["healthz_saturated"]
    print(
        f"\n/healthz with 32 clients saturating the pool ({h['saturated_fraction']:.0%} of samples "
        f"saturated): p50 {h['p50_ms']:.2f} ms, p99 {h['p99_ms']:.2f} ms, max {h['max_ms']:.2f} ms"
    )
    lag = report["loop_lag"]
    print(
        f"the service's event loop over the whole run: {lag['samples']:.0f} timer samples, "
        f"{lag['over_10ms']:.0f} more than 10 ms late, {lag['over_50ms']:.0f} more than 50 ms"
    )
    m = report["memory"]
    print(
        f"memory over {m['requests']} requests after warm-up: {m['rss_before_mib']:.1f} MiB -> "
        f"{m['rss_after_mib']:.1f} MiB ({m['growth']:+.1%})"
    )
    o = report["overhead"]
    print(
        f"\none client, interleaved with the in-process engine ({o['rounds']} rounds of "
        f"{o['per_round']} calls each): engine p50 {o['engine_p50_ms']:.2f} ms, application "
        f"layer {o['app_p50_ms']:.2f} ms"
    )
    for name in ("http", "zenoh"):
        r = o[name]
        lo, hi = r["over_engine_range_ms"]
        print(
            f"  {name:>6}: p50 {r['p50_ms']:.2f} ms, {r['over_engine_ms']:.2f} ms over the "
            f"engine (rounds {lo:.2f} to {hi:.2f}), {r['over_app_ms']:.2f} ms over the "
            "application layer"
        )
    report["summary"] = summary(report, cores)
    print(f"\nsummary (this run, {cores} cores):")
    for line in report["summary"]:
        print(f"  {line}")
    report["checks"] = checks(report)
    print("\nchecks:")
    for t in report["checks"]:
        print(f"  {'ok' if t['met'] else 'FAILED':>6}  {t['what']}: {t['value']}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))


def summary(report: dict[str, Any], cores: int) -> list[str]:
    """The transport overhead at one client (p50 over the in-process engine's, interleaved)
    and requests/s at 8 clients beside the in-process engine's on every core."""
    o = report["overhead"]
    lines = []
    for name in ("http", "zenoh"):
        r = o[name]
        lo, hi = r["over_engine_range_ms"]
        lines.append(
            f"{name} transport overhead at one client: {r['over_engine_ms']:.2f} ms over the "
            f"in-process engine's {o['engine_p50_ms']:.2f} ms (rounds {lo:.2f} to {hi:.2f})"
        )
    engine_rps = cores * 1e3 / o["engine_p50_ms"]
    for name in ("http", "zenoh"):
        eight = next((r for r in report[name] if r["clients"] == 8), None)
        if eight is not None:
            lines.append(
                f"{name} with 8 clients: {eight['rps']:.1f} req/s (the in-process engine on "
                f"{cores} cores: {engine_rps:.1f})"
            )
    return lines


def checks(report: dict[str, Any]) -> list[dict[str, Any]]:
    """What must hold in any run: no errors, /healthz prompt while the pool is saturated,
    memory flat after warm-up."""
    out: list[dict[str, Any]] = []
    errors = sum(r["errors"] for name in ("http", "zenoh", "http_httpx") for r in report[name])
    out.append({"what": "no error at any level", "value": f"{errors}", "met": errors == 0})
    h = report["healthz_saturated"]
    out.append(
        {
            "what": "/healthz < 50 ms with the pool saturated",
            "value": f"max {h['max_ms']:.2f} ms",
            "met": h["max_ms"] < 50,
        }
    )
    m = report["memory"]
    if m["requests"]:
        out.append(
            {
                "what": "memory growth <= 10% over the requests after warm-up",
                "value": f"{m['growth']:+.1%} over {m['requests']}",
                "met": m["growth"] <= 0.10,
            }
        )
    return out


if __name__ == "__main__":
    main()
