"""Service configuration: every option is a flag of `springline serve` and an environment variable.

Environment variables carry the prefix `SPRINGLINE_` (for example `SPRINGLINE_PORT=8800`,
`SPRINGLINE_STORE=postgresql+psycopg://user@host/db`, `SPRINGLINE_ZENOH_CONNECT='["tcp/h:7447"]'`).
"""

from __future__ import annotations

import ipaddress
import os
import uuid
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from springline.schemas.service import Limits
from springline.schemas.topology import resolve_mode


def available_cores() -> int:
    """Every core the process may use (the default number of workers)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def is_loopback(host: str) -> bool:
    """True when `host` names only the local machine."""
    if host in ("localhost", "localhost."):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def endpoint_is_loopback(endpoint: str) -> bool:
    """True when a zenoh endpoint (`tcp/127.0.0.1:7447`, `tls/[::1]:7447#iface=lo`, ...)
    listens on the local machine only."""
    locator = endpoint.split("#", 1)[0].split("?", 1)[0]
    _, _, address = locator.partition("/")
    if locator.startswith("unixsock-stream/"):
        return True
    host, sep, _port = address.rpartition(":")
    return is_loopback(host if sep else address)


MIN_TOKEN_LENGTH = 16
"""Shortest bearer token accepted (a short one can be guessed)."""


class Settings(BaseSettings):
    """Everything `springline serve` can be told; immutable once loaded."""

    model_config = SettingsConfigDict(env_prefix="SPRINGLINE_", frozen=True, extra="ignore")

    host: str = Field(default="127.0.0.1", description="HTTP bind address.")
    port: int = Field(default=8700, ge=0, le=65535, description="HTTP port (0: any free port).")
    workers: int = Field(default_factory=available_cores, ge=1, description="Solver processes.")
    max_queue: int = Field(
        default=32, ge=1, le=10_000, description="Solves waiting for a worker before 503."
    )
    worker_nice: int = Field(
        default=5, ge=0, le=19, description="Niceness of the solver processes over the front end."
    )
    instance: str = Field(default_factory=lambda: uuid.uuid4().hex[:12], pattern=r"^[\w-]+$")
    store: str = Field(
        default="sqlite:///springline.db",
        description="SQLAlchemy URL of the skill store: a SQLite file or a PostgreSQL DSN.",
    )
    token: SecretStr | None = Field(
        default=None,
        description=f"Bearer token for REST (at least {MIN_TOKEN_LENGTH} characters).",
    )
    auth: Literal["auto", "required", "disabled"] = Field(
        default="auto",
        description="auto: a token is required when binding a non-loopback address.",
    )
    insecure: bool = Field(
        default=False,
        description="Allow a zenoh listen endpoint off loopback without a zenoh config file.",
    )
    log_level: str = "info"

    # HTTP connections (uvicorn and the app's own middleware)
    timeout_keep_alive: float = Field(
        default=5.0, gt=0, le=3600, description="Seconds an idle keep-alive connection stays open."
    )
    timeout_headers: float = Field(
        default=10.0, gt=0, le=3600, description="Seconds a client has to send a request's headers."
    )
    timeout_body: float = Field(
        default=30.0, gt=0, le=3600, description="Seconds a client has to send a request's body."
    )
    limit_concurrency: int = Field(
        default=512,
        ge=8,
        le=100_000,
        description="Open connections (and requests) at once; past it idle connections are "
        "closed first, then new requests answered 503.",
    )

    # zenoh
    zenoh: bool = Field(default=True, description="Run the zenoh front end.")
    zenoh_mode: Literal["auto", "peer", "client"] = Field(
        default="auto",
        description="auto: a client when zenoh_connect has one endpoint and zenoh_listen is not "
        "given, else a peer (springline.schemas.topology).",
    )
    zenoh_connect: list[str] = Field(default_factory=list)
    zenoh_listen: list[str] | None = Field(
        default=None, description="Default: tcp/127.0.0.1:7448 as a peer, none as a client."
    )
    zenoh_config: Path | None = Field(default=None, description="A zenoh JSON5 config file.")

    # limits
    max_nodes: int = Field(default=10_000, ge=3)
    max_dimensions: int = Field(default=16, ge=1)
    max_demonstrations: int = Field(default=100, ge=1)
    max_points: int = Field(default=200_000, ge=2)
    max_constraints: int = Field(default=1_000, ge=0)
    max_obstacles: int = Field(default=1_000, ge=0)
    max_samples: int = Field(default=1_000, ge=2)
    max_levels: int = Field(default=100, ge=1)
    max_body_bytes: int = Field(default=16 * 1024 * 1024, ge=1024)
    time_limit: float = Field(default=30.0, gt=0, description="Seconds per solve.")
    kill_grace: float = Field(
        default=0.5, gt=0, description="Seconds past the time limit before a worker is killed."
    )
    worker_max_rss: int = Field(
        default=512,
        ge=32,
        description="MiB of resident memory past which a solver worker is replaced after its "
        "solve (freed memory is first handed back to the system).",
    )
    worker_max_growth: float = Field(
        default=0.25,
        gt=0,
        description="Share over its warm-up size past which a solver worker is replaced after "
        "its solve (as worker_max_rss; whichever is smaller).",
    )

    @model_validator(mode="after")
    def _check_zenoh(self) -> Settings:
        if self.zenoh and (self.zenoh_config is None or "zenoh_mode" in self.model_fields_set):
            resolve_mode(self.zenoh_mode, self._given_listen, self.zenoh_connect)
        return self

    @model_validator(mode="after")
    def _check_auth(self) -> Settings:
        if self.token is not None and len(self.token.get_secret_value()) < MIN_TOKEN_LENGTH:
            raise ValueError(
                f"the token needs at least {MIN_TOKEN_LENGTH} characters "
                "(e.g. `python -c 'import secrets; print(secrets.token_urlsafe(32))'`)"
            )
        if self.auth == "required" and self.token is None:
            raise ValueError("auth=required needs a token (SPRINGLINE_TOKEN or --token)")
        if self.auth == "auto" and self.token is None and not is_loopback(self.host):
            raise ValueError(
                f"binding {self.host} (not loopback) needs a token (--token or SPRINGLINE_TOKEN), "
                "or --auth disabled to serve without authentication"
            )
        exposed = [e for e in self.listen_endpoints if not endpoint_is_loopback(e)]
        if self.zenoh and exposed and self.zenoh_config is None and not self.insecure:
            raise ValueError(
                f"zenoh listening on {', '.join(exposed)} (not loopback) needs --zenoh-config "
                "with TLS and access control (anyone who reaches it may create, reproduce and "
                "delete skills), or --insecure to serve it without"
            )
        return self

    @property
    def _given_listen(self) -> list[str]:
        return [e for e in self.zenoh_listen or [] if e]

    @property
    def resolved_zenoh_mode(self) -> str:
        """`peer` or `client`: the mode, with `auto` resolved from the endpoints."""
        return resolve_mode(self.zenoh_mode, self._given_listen, self.zenoh_connect)

    @property
    def listen_endpoints(self) -> list[str]:
        """The zenoh endpoints to listen on."""
        if self.zenoh_listen is not None:
            return self._given_listen
        return ["tcp/127.0.0.1:7448"] if self.resolved_zenoh_mode == "peer" else []

    @property
    def auth_token(self) -> str | None:
        """The token REST requires, or None when requests need none."""
        if self.auth == "disabled" or self.token is None:
            return None
        return self.token.get_secret_value()

    def limits(self) -> Limits:
        """The limits reported at `GET /v1/limits`."""
        return Limits(
            max_nodes=self.max_nodes,
            max_dimensions=self.max_dimensions,
            max_demonstrations=self.max_demonstrations,
            max_points=self.max_points,
            max_constraints=self.max_constraints,
            max_obstacles=self.max_obstacles,
            max_samples=self.max_samples,
            max_levels=self.max_levels,
            max_body_bytes=self.max_body_bytes,
            time_limit=self.time_limit,
        )
