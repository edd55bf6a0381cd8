"""Fixtures for the SDK tests: one real service process (HTTP and zenoh on loopback)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "service"))

from service_support import ServiceProcess, sample_problem


@pytest.fixture(scope="session")
def sdk_service() -> Iterator[ServiceProcess]:
    """A service for the SDK tests (2 solver workers, SQLite, zenoh on a free port)."""
    with ServiceProcess(workers=2, max_nodes=2000) as svc:
        yield svc


@pytest.fixture
def problem() -> dict[str, Any]:
    """A feasible 3-D problem of 30 nodes with two obstacles."""
    return sample_problem(30)
