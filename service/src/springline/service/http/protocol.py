"""uvicorn's httptools protocol with the two connection limits uvicorn lacks.

- A header deadline: a connection must deliver a request's headers within `timeout_headers`
  seconds of connecting (or of starting the next request on a kept-alive connection), or it
  is closed; uvicorn itself waits for ever for a client that connects and sends nothing.
- A header size bound: more than `MAX_HEADER_BYTES` before the headers end is answered
  431 and the connection closed (llhttp itself accepts headers of any size).
- Idle connections go first: when the open connections reach `limit_concurrency`, the one
  idle the longest (no request in flight) is closed, so that idle sockets cannot take every
  place and a new client (`/healthz`) still gets in; uvicorn answers 503 only when every
  connection is busy.

- uvicorn's own 503 past `limit_concurrency` (plain text) goes out as a problem document with
  `Retry-After`, as every other refusal.

`protocol_class(timeout_headers)` is passed as uvicorn's `http` setting (its documented way
to plug a protocol class in).
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

from uvicorn.protocols.http.flow_control import service_unavailable
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

MAX_HEADER_BYTES = 64 * 1024
"""Most bytes of request line and headers (h11's default bound, which httptools lacks)."""

_TOO_LARGE = (
    b"HTTP/1.1 431 Request Header Fields Too Large\r\n"
    b"content-type: application/problem+json\r\nconnection: close\r\ncontent-length: %d\r\n\r\n"
)


class LimitedHttpToolsProtocol(HttpToolsProtocol):
    """HttpToolsProtocol with a header deadline and idle-first eviction (module docstring)."""

    timeout_headers: float = 10.0

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._header_timer: asyncio.TimerHandle | None = None
        self._idle_since = time.monotonic()
        self._header_bytes = 0
        self._refused = False

    # -- the header deadline ------------------------------------------------------------------

    def _arm_header_timer(self) -> None:
        if self._header_timer is None:
            self._header_timer = self.loop.call_later(self.timeout_headers, self._headers_late)

    def _disarm_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _headers_late(self) -> None:
        self._header_timer = None
        if not self.transport.is_closing():
            self.logger.info("headers not received within %.3g s: closed", self.timeout_headers)
            self.transport.close()

    def _in_flight(self) -> bool:
        return self.cycle is not None and not self.cycle.response_complete

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._evict_idle()
        super().connection_made(transport)
        self._idle_since = time.monotonic()
        self._arm_header_timer()

    def data_received(self, data: bytes) -> None:
        if self._refused:
            return
        if not self._in_flight():
            self._arm_header_timer()  # a new request starts: its headers have a deadline
        reading_headers = self._header_timer is not None
        super().data_received(data)
        if reading_headers and self._header_timer is not None:  # the headers have not ended
            self._header_bytes += len(data)
            if self._header_bytes > MAX_HEADER_BYTES:
                self._refuse_headers()

    def _refuse_headers(self) -> None:
        self._disarm_header_timer()
        body = (
            b'{"type":"https://springline.dev/problems/http-431","title":"Request header '
            b'fields too large","status":431,"detail":"more than %d bytes of headers"}'
            % MAX_HEADER_BYTES
        )
        self.transport.write(_TOO_LARGE % len(body) + body)
        # a lingering close: end our side, drop what still arrives, close shortly after; a
        # close with unread bytes would reset the connection and lose the 431 on its way
        self._refused = True
        if self.transport.can_write_eof():
            self.transport.write_eof()
        self.loop.call_later(2.0, self.transport.close)

    def on_headers_complete(self) -> None:
        self._disarm_header_timer()
        self._header_bytes = 0
        super().on_headers_complete()

    def on_response_complete(self) -> None:
        self._idle_since = time.monotonic()
        super().on_response_complete()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm_header_timer()
        super().connection_lost(exc)

    def _start_asgi_task(self, cycle: Any, app: Any) -> None:
        if app is service_unavailable:  # uvicorn's refusal past limit_concurrency
            app = _overloaded
        super()._start_asgi_task(cycle, app)

    # -- idle connections go first ----------------------------------------------------------------

    def _evict_idle(self) -> None:
        """Close the longest-idle connections until this new one fits under the limit."""
        limit = self.limit_concurrency
        if limit is None or len(self.connections) < limit - 1:
            return
        idle = [
            c
            for c in self.connections
            if isinstance(c, LimitedHttpToolsProtocol)
            and not c._in_flight()
            and not c.transport.is_closing()
        ]
        idle.sort(key=lambda c: c._idle_since)
        excess = len(self.connections) - (limit - 1) + 1
        for conn in idle[:excess]:
            conn.transport.close()
            self.connections.discard(conn)  # its place is free now, not when the close lands


_OVERLOADED = (
    b'{"type":"https://springline.dev/problems/overloaded","title":"Overloaded","status":503,'
    b'"detail":"every connection the service takes is busy; retry shortly"}'
)


async def _overloaded(scope: Any, receive: Any, send: Any) -> None:
    """503 `overloaded` as a problem document (what uvicorn answers past its limit)."""
    await send(
        {
            "type": "http.response.start",
            "status": 503,
            "headers": [
                (b"content-type", b"application/problem+json"),
                (b"content-length", str(len(_OVERLOADED)).encode()),
                (b"retry-after", b"1"),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": _OVERLOADED})


def protocol_class(timeout_headers: float) -> type[LimitedHttpToolsProtocol]:
    """The protocol class for uvicorn's `http` setting with this header deadline."""
    return type(
        "SpringlineHttpProtocol", (LimitedHttpToolsProtocol,), {"timeout_headers": timeout_headers}
    )
