"""Fresh PostgreSQL databases on the CI cluster (scripts/ci-services.sh exports its DSN)."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

PG_ENV = "SPRINGLINE_TEST_PG_DSN"


def pg_dsn() -> str:
    """The cluster's DSN; skip the test without it (fail it where CI requires PostgreSQL)."""
    dsn = os.environ.get(PG_ENV)
    if not dsn:
        if os.environ.get("SPRINGLINE_TEST_PG_REQUIRED"):
            pytest.fail(f"{PG_ENV} is required here but not set")
        pytest.skip(f"PostgreSQL tests need {PG_ENV} (source scripts/ci-services.sh)")
    return dsn


@contextmanager
def fresh_database(prefix: str = "sl") -> Iterator[str]:
    """A new empty database for the block, as a SQLAlchemy URL; dropped (its connections
    closed) afterwards."""
    import psycopg

    dsn = pg_dsn()
    name = f"{prefix}_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(dsn, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    try:
        yield f"{dsn.rpartition('/')[0]}/{name}"
    finally:
        drop_database(name)


def drop_database(name: str) -> None:
    """Drop database `name` now, closing its connections (a store that loses its database)."""
    import psycopg

    with psycopg.connect(pg_dsn(), autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
