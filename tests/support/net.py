"""Loopback ports and zenoh endpoints for processes started by the tests and benchmarks."""

from __future__ import annotations

import socket


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def endpoint(port: int) -> str:
    """The explicit zenoh endpoint of a loopback port."""
    return f"tcp/127.0.0.1:{port}"
