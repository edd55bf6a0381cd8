"""Prometheus metrics: requests, latencies, solve times, queue depth (one registry per service)."""

from __future__ import annotations

import asyncio
import time
from typing import Any, Protocol

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest


class PoolCounts(Protocol):
    """What the metrics read of the solver pool."""

    workers: int
    restarts: int
    recycled: int
    abandoned: int

    @property
    def queue_depth(self) -> int: ...

    def status(self) -> Any: ...


LATENCY_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30)


class Metrics:
    """The service's metrics; `render()` is the `/metrics` body."""

    content_type = "text/plain; version=0.0.4; charset=utf-8"

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "springline_requests",
            "Requests answered, by transport, route and status.",
            ["transport", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "springline_request_seconds",
            "Time from request to response, by transport and route.",
            ["transport", "route"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.solve = Histogram(
            "springline_solve_seconds",
            "Time a solver worker spent on one operation.",
            ["operation", "status"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.queue_depth = Gauge(
            "springline_queue_depth", "Solves waiting for a worker.", registry=self.registry
        )
        self.busy = Gauge(
            "springline_workers_busy", "Solver workers at work.", registry=self.registry
        )
        self.workers = Gauge("springline_workers", "Solver workers.", registry=self.registry)
        self.replaced = Gauge(
            "springline_workers_replaced",
            "Solver workers replaced since the start, by why: killed (past a deadline, dead, "
            "or its request abandoned) or recycled (its memory past the bound).",
            ["reason"],
            registry=self.registry,
        )
        self.abandoned = Gauge(
            "springline_requests_abandoned",
            "Solves whose caller gave up before the answer (dropped from the queue, or the "
            "worker running it replaced).",
            registry=self.registry,
        )
        self.loop_lag = Histogram(
            "springline_event_loop_lag_seconds",
            "How late the front end's event loop ran a 50 ms timer (what a request or "
            "/healthz waits before it is even read).",
            buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1),
            registry=self.registry,
        )
        self.demonstrations = Counter(
            "springline_demonstrations_received",
            "Demonstrations published on zenoh, by outcome.",
            ["outcome"],
            registry=self.registry,
        )

    def observe_request(self, transport: str, route: str, status: int, seconds: float) -> None:
        """Count one answered request."""
        self.requests.labels(transport, route, str(status)).inc()
        self.latency.labels(transport, route).observe(seconds)

    def observe_solve(self, operation: str, status: int, seconds: float) -> None:
        """Record one solve (called by the pool)."""
        self.solve.labels(operation, str(status)).observe(seconds)

    def track_pool(self, pool: PoolCounts) -> None:
        """Read the pool's counts at scrape time."""
        self.queue_depth.set_function(lambda: pool.queue_depth)
        self.busy.set_function(lambda: pool.status().busy)
        self.workers.set(pool.workers)
        self.replaced.labels("killed").set_function(lambda: pool.restarts - pool.recycled)
        self.replaced.labels("recycled").set_function(lambda: pool.recycled)
        self.abandoned.set_function(lambda: pool.abandoned)

    def render(self) -> bytes:
        """The Prometheus text exposition."""
        return generate_latest(self.registry)


async def watch_loop_lag(metrics: Metrics, period: float = 0.05) -> None:
    """Measure the event loop's lag until cancelled: sleep `period`, record the overshoot."""
    while True:
        t0 = time.perf_counter()
        await asyncio.sleep(period)
        metrics.loop_lag.observe(max(0.0, time.perf_counter() - t0 - period))
