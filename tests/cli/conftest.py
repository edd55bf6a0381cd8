"""Fixtures for the CLI tests: a real service process for the operator's commands."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "service"))

from service_support import ServiceProcess


@pytest.fixture(scope="module")
def cli_service() -> Iterator[ServiceProcess]:
    """A service (one solver worker, SQLite, zenoh on a free loopback port)."""
    with ServiceProcess(workers=1) as svc:
        yield svc
