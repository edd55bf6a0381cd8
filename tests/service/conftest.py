"""Fixtures for the service tests: real service processes, SQLite and PostgreSQL stores.

Helpers shared by the test modules (and by tests/client, tests/engine and bench/) live in
`service_support.py` (put on sys.path here).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from service_support import ServiceProcess, sample_problem
from support.pg import fresh_database


@pytest.fixture
def pg_url() -> Iterator[str]:
    """A fresh, empty PostgreSQL database (dropped afterwards), as a SQLAlchemy URL."""
    with fresh_database() as url:
        yield url


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    """A SQLite file store in a temporary directory."""
    return f"sqlite:///{tmp_path / 'store.db'}"


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request: pytest.FixtureRequest) -> str:
    """Each test runs on SQLite and on PostgreSQL."""
    if request.param == "sqlite":
        return request.getfixturevalue("sqlite_url")
    return request.getfixturevalue("pg_url")


@pytest.fixture(scope="session")
def service() -> Iterator[ServiceProcess]:
    """One service process (2 solver workers, SQLite) shared by the read-mostly tests; its
    queue holds the fifty concurrent clients of test_http (past it they would be 503s)."""
    with ServiceProcess(workers=2, max_nodes=2000, max_body_bytes=2_000_000, max_queue=64) as svc:
        yield svc


@pytest.fixture
def problem() -> dict[str, Any]:
    """A feasible 3-D problem of 100 nodes with two obstacles."""
    return sample_problem(100)


@pytest.fixture
def small_problem() -> dict[str, Any]:
    """A feasible 3-D problem of 20 nodes with two obstacles."""
    return sample_problem(20)
