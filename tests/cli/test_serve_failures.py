"""`springline serve` start-up failures: each is one line on standard error and its own exit
code (`springline.schemas.errors`), never a traceback."""

from __future__ import annotations

import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from service_support import free_port

from springline.schemas.errors import (
    EXIT_ADDRESS_IN_USE,
    EXIT_CODES,
    EXIT_STORE_UNREACHABLE,
    EXIT_ZENOH,
)


def serve(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """`springline serve` with one worker, a SQLite store and free ports, plus `args`."""
    store = f"sqlite:///{tmp_path / 'store.db'}"
    listen = f"tcp/127.0.0.1:{free_port()}"
    base = ["--workers", "1", "--port", str(free_port()), "--store", store, "--listen", listen]
    return subprocess.run(
        [sys.executable, "-m", "springline.cli", "serve", *base, *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def _one_line(done: subprocess.CompletedProcess[str], code: int, *words: str) -> None:
    lines = done.stderr.strip().splitlines()
    assert done.returncode == code, done.stderr
    assert len(lines) == 1 and lines[0].startswith("springline serve: "), done.stderr
    for word in words:
        assert word in lines[0]


@pytest.fixture
def taken() -> Iterator[int]:
    """A loopback port with a listener on it."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        yield sock.getsockname()[1]


def test_database_unreachable(tmp_path: Path) -> None:
    closed = free_port()
    done = serve(tmp_path, "--store", f"postgresql://nobody:secret@127.0.0.1:{closed}/db")
    _one_line(done, EXIT_STORE_UNREACHABLE, f"127.0.0.1:{closed}", "refused")
    assert "secret" not in done.stderr


def test_http_port_in_use(tmp_path: Path, taken: int) -> None:
    _one_line(serve(tmp_path, "--port", str(taken)), EXIT_ADDRESS_IN_USE, str(taken), "in use")


def test_bad_zenoh_configuration(tmp_path: Path, taken: int) -> None:
    broken = tmp_path / "zenoh.json5"
    broken.write_text('{ mode: "peer", listen: ')
    _one_line(serve(tmp_path, "--zenoh-config", str(broken)), EXIT_ZENOH, str(broken), "line 1")
    _one_line(serve(tmp_path, "--connect", "nonsense"), EXIT_ZENOH, "nonsense")
    listen = f"tcp/127.0.0.1:{taken}"
    _one_line(serve(tmp_path, "--listen", listen), EXIT_ZENOH, listen, "in use")


def test_the_codes_are_distinct_and_documented() -> None:
    codes = [EXIT_STORE_UNREACHABLE, EXIT_ADDRESS_IN_USE, EXIT_ZENOH]
    assert len(set(codes)) == 3 and set(codes) <= set(EXIT_CODES)
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    for code in EXIT_CODES:
        assert f"| {code} |" in readme, code
