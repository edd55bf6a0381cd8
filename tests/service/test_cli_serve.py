"""`springline serve`: options, refusals of bad settings, and the documented zenoh config."""

from __future__ import annotations

import contextlib
import re
import subprocess
import sys
import time
from pathlib import Path

import httpx
import zenoh
from service_support import free_port
from typer.testing import CliRunner

from springline.cli.main import app

DOCS = Path(__file__).resolve().parents[2] / "docs" / "service.md"


def test_help_lists_the_options() -> None:
    result = CliRunner().invoke(app, ["serve", "--help"])
    assert result.exit_code == 0
    for option in ("--host", "--port", "--workers", "--store", "--token", "--connect", "--listen"):
        assert option in result.output


def test_non_loopback_without_token_is_refused() -> None:
    result = CliRunner().invoke(app, ["serve", "--host", "0.0.0.0"])
    assert result.exit_code == 2
    assert "token" in result.output


def test_serve_runs_and_stops(tmp_path: Path) -> None:
    port = free_port()
    proc = subprocess.Popen(
        [
            sys.executable, "-c", "from springline.cli.main import app; app()", "serve",
            "--port", str(port), "--workers", "1", "--no-zenoh",
            "--store", f"sqlite:///{tmp_path / 's.db'}", "--log-level", "warning",
        ]
    )  # fmt: skip
    try:
        ready = False
        for _ in range(1200):
            with contextlib.suppress(httpx.HTTPError):
                ready = httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200
            if ready or proc.poll() is not None:
                break
            time.sleep(0.05)
        assert ready
        assert httpx.get(f"http://127.0.0.1:{port}/v1/limits").json()["max_nodes"] == 10_000
    finally:
        proc.terminate()
        # uvicorn shuts down gracefully, then re-raises SIGTERM: -15 (or 0) is a clean exit.
        assert proc.wait(timeout=30) in (0, -15)


def test_documented_zenoh_security_config_loads() -> None:
    (block,) = re.findall(r"```json5\n(.*?)```", DOCS.read_text(), flags=re.S)
    cfg = zenoh.Config.from_json5(block)
    assert cfg.get_json("transport/link/tls/enable_mtls") == "true"
    assert '"deny"' in cfg.get_json("access_control/default_permission")
