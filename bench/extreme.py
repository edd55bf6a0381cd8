"""Extreme finite values against a real service: how many answers are server errors.

    uv run python bench/extreme.py                      # 2,000 requests, 4 clients
    uv run python bench/extreme.py --requests 10000 --clients 4 --seed 7

Starts the service (uvicorn on loopback, 2 solver workers, SQLite) and sends requests
built by `tests/reliability/extreme_values.py` (the property test's generator, here with
a seeded random source): the README's example with fields at the edges of the float
range, whole problems rescaled by extreme factors, degenerate geometry, on reproduce,
sensitivity and family. Prints the count of each status and problem type, the 5xx other
than 503 overload/timeout (the issue's target is 0 over 10,000) and the request rate.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx

# the generator lives with the property test, the service helpers with the service tests
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "service"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "reliability"))
from extreme_values import random_request
from service_support import ServiceProcess


def _one(client: httpx.Client, seed: int) -> tuple[int, str]:
    path, body = random_request(random.Random(seed))
    content = json.dumps(body, allow_nan=False).encode()
    r = client.post(path, content=content, headers={"content-type": "application/json"})
    kind = "result" if r.status_code < 400 else r.json().get("type", "?").rsplit("/", 1)[-1]
    return r.status_code, kind


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    seeds = [args.seed * 1_000_003 + i for i in range(args.requests)]
    counts: Counter[tuple[int, str]] = Counter()
    with ServiceProcess(workers=2, max_nodes=2000, time_limit=20.0) as svc:
        limits = httpx.Limits(max_connections=args.clients)
        with httpx.Client(base_url=svc.url, timeout=120.0, limits=limits) as client:
            t0 = time.perf_counter()
            with ThreadPoolExecutor(args.clients) as pool:
                for status, kind in pool.map(lambda s: _one(client, s), seeds):
                    counts[(status, kind)] += 1
            seconds = time.perf_counter() - t0
    for (status, kind), n in sorted(counts.items()):
        print(f"{status} {kind:<20} {n:>7}")
    errors = sum(n for (s, k), n in counts.items() if s >= 500 and (s, k) not in _ALLOWED)
    print(
        f"requests {args.requests}, server errors (5xx other than 503 overload/timeout) "
        f"{errors}, {args.requests / seconds:.0f} requests/s over {seconds:.1f} s"
    )


_ALLOWED = {(503, "overloaded"), (503, "timeout")}

if __name__ == "__main__":
    main()
