"""What this machine allows a zenoh query at one client: the overhead over the in-process
solve of the least a service can do, with none of Springline's service code in the path.

    uv run python bench/floor.py               # both set-ups, 12 rounds of 40 calls
    uv run python bench/floor.py --rounds 20

Two minimal front ends answer `floor/solve` for the benchmark's problem (3-D, N = 100, two
obstacles, confidence on), parsed once in advance; the reply is a fixed 11 KB (the size of
that problem's Reproduction), so neither JSON, validation nor serialisation is timed:

- `inline`: the zenoh callback solves and replies itself (no second process; not an option
  for the service, whose solves must leave the front end free);
- `process`: the callback hands the request to a solver process over a socket pair, a
  reader thread replies with its answer (a thread waiting on the solver, as the service's
  pool has one per worker).

Each is measured in alternating blocks with the same solve in this process, so the
machine's slow and fast phases fall on both sides; the figure is the median over the rounds
of (one client's p50 - the in-process p50). `bench/service.py` measures the service itself
the same way: its overhead minus this floor is what Springline's own code costs.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import socket
import statistics
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from multiprocessing.synchronize import Event
from pathlib import Path

import zenoh

from springline import engine
from springline.schemas import Problem

# the service helpers live with the service tests
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "service"))
from service_support import free_port, interleaved_p50s, sample_problem

KEY = "floor/solve"
REPLY = b"x" * 10992
NICE = 5  # the service's default worker niceness (and this load generator's)


def _config(listen: list[str], connect: list[str]) -> zenoh.Config:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
    return cfg


def _problem() -> Problem:
    return Problem.model_validate(sample_problem(100, confidence=True))


def _solver(sock: socket.socket, other: socket.socket) -> None:
    """Solve once per request on `sock`, answering REPLY (`other`, the front end's end
    inherited by the fork, is closed: its closing ends this)."""
    other.close()
    os.nice(NICE)
    problem = _problem()
    engine.solve(problem)
    while True:
        if not sock.recv(1 << 16):
            return
        engine.solve(problem)
        sock.sendall(REPLY)


def _front(endpoint: str, setup: str, ready: Event) -> None:
    """Serve KEY on `endpoint` until killed, the `inline` or the `process` way."""
    session = zenoh.open(_config([endpoint], []))
    if setup == "inline":
        problem = _problem()
        engine.solve(problem)

        def inline(query: zenoh.Query) -> None:
            if query.payload is not None:
                query.payload.to_bytes()  # read the request, as a service would
            engine.solve(problem)
            query.reply(query.key_expr, REPLY)
            query.drop()

        handler: Callable[[zenoh.Query], None] = inline
    else:
        mine, theirs = socket.socketpair()
        mp.get_context("fork").Process(target=_solver, args=(theirs, mine), daemon=True).start()
        theirs.close()
        waiting: deque[zenoh.Query] = deque()

        def handover(query: zenoh.Query) -> None:
            waiting.append(query)
            mine.sendall(query.payload.to_bytes() if query.payload is not None else b"")

        def replies() -> None:
            while True:
                got = 0
                while got < len(REPLY):
                    got += len(mine.recv(1 << 16))
                query = waiting.popleft()
                query.reply(query.key_expr, REPLY)
                query.drop()

        threading.Thread(target=replies, daemon=True).start()
        handler = handover
    queryable = session.declare_queryable(KEY, handler, complete=True)
    ready.set()
    try:
        while True:
            time.sleep(3600)
    finally:
        queryable.undeclare()
        session.close()


def measure(setup: str, rounds: int, per_round: int) -> dict[str, float]:
    """One set-up's overhead at one client, interleaved with the in-process solve."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ctx = mp.get_context("spawn")
    ready = ctx.Event()
    front = ctx.Process(target=_front, args=(endpoint, setup, ready))
    front.start()
    try:
        if not ready.wait(60):
            raise RuntimeError(f"the {setup} front end did not start")
        problem = _problem()
        payload = json.dumps(sample_problem(100, confidence=True)).encode()
        with zenoh.open(_config([], [endpoint])) as session:
            time.sleep(0.5)

            def query() -> None:
                for reply in session.get(KEY, payload=payload, timeout=30):
                    if reply.ok is None:
                        raise RuntimeError("the front end answered an error")

            for _ in range(40):  # warm-up
                query()
                engine.solve(problem)
            blocks = {"engine": lambda: engine.solve(problem), "zenoh": query}
            p50s = interleaved_p50s(blocks, rounds, per_round)
    finally:
        front.kill()
        front.join()
    over = [z - e for z, e in zip(p50s["zenoh"], p50s["engine"], strict=True)]
    return {
        "engine_p50_ms": statistics.median(p50s["engine"]),
        "zenoh_p50_ms": statistics.median(p50s["zenoh"]),
        "over_engine_ms": statistics.median(over),
        "low_ms": min(over),
        "high_ms": max(over),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=12)
    parser.add_argument("--per-round", type=int, default=40)
    parser.add_argument("--json", default=None, help="Write the figures to this file.")
    args = parser.parse_args()
    os.nice(NICE)
    report = {}
    print("zenoh at one client over the in-process solve (3-D, N = 100, obstacles, confidence)")
    for setup in ("inline", "process"):
        r = report[setup] = measure(setup, args.rounds, args.per_round)
        print(
            f"  {setup:>8}: engine p50 {r['engine_p50_ms']:.2f} ms, zenoh p50 "
            f"{r['zenoh_p50_ms']:.2f} ms, {r['over_engine_ms']:.2f} ms over the engine "
            f"(rounds {r['low_ms']:.2f} to {r['high_ms']:.2f}; ratio "
            f"{r['zenoh_p50_ms'] / r['engine_p50_ms']:.3f})"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)


if __name__ == "__main__":
    main()
