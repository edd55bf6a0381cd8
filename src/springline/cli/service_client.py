"""What the operator's commands (`skills`, `health`) share: where the service is, one SDK client
over HTTP or zenoh, and the exit code of each failure.

Nothing heavy at module level: the SDK (httpx, pydantic, zenoh) loads when a command runs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Annotated, Any, TypeVar

import typer

T = TypeVar("T")

DEFAULT_URL = "http://127.0.0.1:8700"
DEFAULT_ZENOH = "tcp/127.0.0.1:7448"

UrlOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--url",
        metavar="URL",
        help="Service base URL (repeat for several instances; default: $SPRINGLINE_URL "
        f"or {DEFAULT_URL}).",
    ),
]
ZenohOpt = Annotated[
    bool, typer.Option("--zenoh", help="Talk to the service over zenoh instead of HTTP.")
]
ConnectOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--connect",
        metavar="ENDPOINT",
        help=f"zenoh endpoint to connect to (repeat; implies --zenoh; default: {DEFAULT_ZENOH}).",
    ),
]
DEFAULT_MODE = "auto"
"""As every Springline process: a client of one --connect endpoint (a service or a router)."""
ModeOpt = Annotated[
    str,
    typer.Option(
        "--mode",
        metavar="MODE",
        help="zenoh mode: auto (a client of one --connect endpoint, a service or a router; "
        "else a peer), peer (direct connections only) or client.",
    ),
]
TokenOpt = Annotated[
    str | None,
    typer.Option(
        "--token",
        metavar="TOKEN",
        help="Bearer token for HTTP (better: $SPRINGLINE_TOKEN).",
        show_default=False,
    ),
]
TimeoutOpt = Annotated[
    float, typer.Option("--timeout", metavar="SECONDS", help="Seconds to wait for an answer.")
]


class Target:
    """Where the service is and how to reach it (the options every command takes)."""

    def __init__(
        self,
        urls: list[str] | None,
        zenoh: bool,
        connect: list[str] | None,
        mode: str,
        token: str | None,
        timeout: float,
    ) -> None:
        env_url = os.environ.get("SPRINGLINE_URL")
        self.urls = [u for u in urls or [] if u] or [env_url or DEFAULT_URL]
        self.zenoh = zenoh or bool(connect)
        self.connect = [e for e in connect or [] if e] or [DEFAULT_ZENOH]
        self.mode = mode
        self.token = token if token is not None else os.environ.get("SPRINGLINE_TOKEN")
        self.timeout = timeout

    @property
    def where(self) -> str:
        """The service's address in words, for messages."""
        if self.zenoh:
            return "zenoh " + ", ".join(self.connect)
        return ", ".join(self.urls)

    @contextmanager
    def client(self, **options: Any) -> Iterator[Any]:
        """An SDK client (`Client` or `ZenohClient`), closed afterwards."""
        import springline.client as sdk

        with failures(self):
            if self.zenoh:
                client: Any = sdk.ZenohClient(
                    self.connect,
                    mode=self.mode,
                    timeout=self.timeout,
                    wait=min(self.timeout, 5.0),
                    connect_timeout=min(self.timeout, 10.0),
                    **options,
                )
            else:
                client = sdk.Client(self.urls, token=self.token, timeout=self.timeout, **options)
            try:
                yield client
            finally:
                client.close()


def target(
    url: UrlOpt = None,
    zenoh: ZenohOpt = False,
    connect: ConnectOpt = None,
    mode: ModeOpt = DEFAULT_MODE,
    token: TokenOpt = None,
    timeout: TimeoutOpt = 30.0,
) -> Target:
    """The options every operator command takes, as one `Target` (a typer dependency-style
    helper: commands declare the same parameters and pass them here)."""
    return Target(url, zenoh, connect, mode, token, timeout)


@contextmanager
def failures(where: Target) -> Iterator[None]:
    """Turn the SDK's exceptions into the CLI's output and exit codes: a refusal prints its
    problem document on standard error (exit 2, 3, 4 or 1), no answer one line (exit 9); a
    zenoh mode that cannot work with the endpoints is invalid input (exit 2) naming the option."""
    import springline.client as sdk
    from springline.schemas.errors import (
        EXIT_INVALID,
        EXIT_UNREACHABLE,
        exit_code,
        problem_document,
    )

    try:
        yield
    except sdk.TopologyError as exc:
        detail = f"cannot open the zenoh session: {exc}"
        doc = problem_document("invalid-input", detail, [exc.field])
        typer.echo(doc.model_dump_json(exclude_none=True, indent=2), err=True)
        raise typer.Exit(EXIT_INVALID) from None
    except sdk.ProblemError as exc:
        typer.echo(exc.problem.model_dump_json(exclude_none=True, indent=2), err=True)
        raise typer.Exit(exit_code(exc.problem)) from None
    except sdk.NoServiceError as exc:  # it names the keys, the endpoints and the time
        typer.echo(f"springline: {exc}", err=True)
        raise typer.Exit(EXIT_UNREACHABLE) from None
    except sdk.TransportError as exc:
        typer.echo(f"springline: no service answered at {where.where}: {exc}", err=True)
        raise typer.Exit(EXIT_UNREACHABLE) from None


def emit(value: Any) -> None:
    """Print a model, or a list of models, as indented JSON on standard output."""
    from pydantic import BaseModel

    def plain(v: Any) -> Any:
        return v.model_dump(mode="json", exclude_none=True) if isinstance(v, BaseModel) else v

    data = [plain(v) for v in value] if isinstance(value, list) else plain(value)
    typer.echo(json.dumps(data, indent=2))


def call(where: Target, action: Callable[[Any], T], **options: Any) -> T:
    """Run `action(client)` against the service; failures become exit codes."""
    with where.client(**options) as client, failures(where):
        return action(client)
