"""`springline serve`: options, refusals of bad settings, and the documented zenoh config."""

from __future__ import annotations

import contextlib
import re
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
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


def test_non_loopback_zenoh_listen_needs_a_config_or_insecure(tmp_path: Path) -> None:
    from pydantic import ValidationError

    from springline.service.settings import Settings

    result = CliRunner().invoke(app, ["serve", "--listen", "tcp/0.0.0.0:7449"])
    assert result.exit_code == 2 and "--insecure" in result.output
    for endpoint in ("tcp/0.0.0.0:7449", "tls/[::]:7449", "udp/192.168.1.5:7449#iface=eth0"):
        with pytest.raises(ValidationError, match="zenoh-config"):
            Settings(zenoh_listen=[endpoint])
        assert Settings(zenoh_listen=[endpoint], insecure=True).listen_endpoints == [endpoint]
        config = tmp_path / "z.json5"
        config.write_text("{}")
        assert Settings(zenoh_listen=[endpoint], zenoh_config=config)
    for endpoint in ("tcp/127.0.0.1:7449", "tcp/[::1]:7449", "tcp/localhost:7449"):
        assert Settings(zenoh_listen=[endpoint]).listen_endpoints == [endpoint]
    assert Settings(zenoh_listen=["tcp/0.0.0.0:7449"], zenoh=False)  # no zenoh: nothing exposed
