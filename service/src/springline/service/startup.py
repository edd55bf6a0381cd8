"""Start-up failures of a service process, each one line for the operator and its own exit code.

`serve` binds its HTTP socket, opens the store and starts zenoh before uvicorn runs, so that a
database that does not answer, a port in use or a bad zenoh configuration ends the process
with one clear line (`StartupError`) instead of uvicorn's lifespan tracebacks.
"""

from __future__ import annotations

import errno
import re
import socket

from springline.schemas.errors import EXIT_ADDRESS_IN_USE, EXIT_STORE_UNREACHABLE, EXIT_ZENOH


class StartupError(Exception):
    """The service cannot start: `str(exc)` is the one line to print, `code` the exit code."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


def reason(exc: BaseException) -> str:
    """The first line of what went wrong (the driver's own message, not SQLAlchemy's wrapper)."""
    inner = getattr(exc, "orig", None) or exc
    text = str(inner).strip() or type(inner).__name__
    return text.splitlines()[0].strip()


def safe_url(url: str) -> str:
    """The store URL without its password."""
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url.split("@")[-1]


def store_error(url: str, exc: BaseException) -> StartupError:
    """The store at `url` could not be opened."""
    return StartupError(
        EXIT_STORE_UNREACHABLE, f"cannot open the store {safe_url(url)}: {reason(exc)}"
    )


_RUST_PLACE = re.compile(r"\s+at \S+\.rs:\d+\.?")
_JSON5_MSG = re.compile(r'msg: "(.*?)(?<!\\)"')
_PARSE_AT = re.compile(r"-->\s*(\d+):(\d+).*\n\s*=\s*(.+)", re.DOTALL)


def zenoh_reason(exc: BaseException) -> str:
    """zenoh's message on one line, without the Rust source locations and error wrappers."""
    text = _RUST_PLACE.sub("", str(exc)).strip()
    parse = _PARSE_AT.search(text)
    if parse:  # a JSON5 syntax error drawn over several lines
        line, column, what = parse.groups()
        return f"line {line}, column {column}: {what.strip()}"
    inner = _JSON5_MSG.search(text)
    if inner:
        text = inner.group(1)
    return " ".join(text.split()).rstrip(".") or type(exc).__name__


def zenoh_error(exc: BaseException, config_file: object = None) -> StartupError:
    """zenoh refused the configuration (from `config_file`, when one is given) or an endpoint."""
    where = f" with {config_file}" if config_file is not None else ""
    return StartupError(EXIT_ZENOH, f"cannot start zenoh{where}: {zenoh_reason(exc)}")


def bind_http(host: str, port: int) -> socket.socket:
    """The listening HTTP socket (as uvicorn binds it: SO_REUSEADDR, inheritable), or a
    `StartupError` naming the address."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host.strip("[]"), port))
    except OSError as exc:
        sock.close()
        what = "is in use" if exc.errno == errno.EADDRINUSE else f"cannot be bound: {exc.strerror}"
        raise StartupError(
            EXIT_ADDRESS_IN_USE,
            f"the HTTP address {host}:{port} {what} (choose another with --port or --host)",
        ) from None
    sock.set_inheritable(True)
    return sock
