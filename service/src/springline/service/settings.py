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


class Settings(BaseSettings):
    """Everything `springline serve` can be told; immutable once loaded."""

    model_config = SettingsConfigDict(env_prefix="SPRINGLINE_", frozen=True, extra="ignore")

    host: str = Field(default="127.0.0.1", description="HTTP bind address.")
    port: int = Field(default=8700, ge=0, le=65535, description="HTTP port (0: any free port).")
    workers: int = Field(default_factory=available_cores, ge=1, description="Solver processes.")
    max_queue: int = Field(default=1000, ge=1, description="Solves waiting before 503.")
    worker_nice: int = Field(
        default=5, ge=0, le=19, description="Niceness of the solver processes over the front end."
    )
    instance: str = Field(default_factory=lambda: uuid.uuid4().hex[:12], pattern=r"^[\w-]+$")
    store: str = Field(
        default="sqlite:///springline.db",
        description="SQLAlchemy URL of the skill store: a SQLite file or a PostgreSQL DSN.",
    )
    token: SecretStr | None = Field(default=None, description="Bearer token for REST.")
    auth: Literal["auto", "required", "disabled"] = Field(
        default="auto",
        description="auto: a token is required when binding a non-loopback address.",
    )
    log_level: str = "info"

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

    @model_validator(mode="after")
    def _check_zenoh(self) -> Settings:
        if self.zenoh and (self.zenoh_config is None or "zenoh_mode" in self.model_fields_set):
            resolve_mode(self.zenoh_mode, self._given_listen, self.zenoh_connect)
        return self

    @model_validator(mode="after")
    def _check_auth(self) -> Settings:
        if self.auth == "required" and self.token is None:
            raise ValueError("auth=required needs a token (SPRINGLINE_TOKEN or --token)")
        if self.auth == "auto" and self.token is None and not is_loopback(self.host):
            raise ValueError(
                f"binding {self.host} (not loopback) needs a token (--token or SPRINGLINE_TOKEN), "
                "or --auth disabled to serve without authentication"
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
