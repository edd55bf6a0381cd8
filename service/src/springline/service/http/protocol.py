"""uvicorn's httptools protocol with a response's head and body sent in one write.

uvicorn writes the status line and headers of a response when the application starts it,
and the body when it sends it: two socket writes, two TCP segments, and a client that
reads a response in two wake-ups. Here a write waits for the next one until the end of
the loop's turn, and the two leave together: a response's head and body are written in the
same turn, so they reach the socket in one write, as soon as the body is written.
"""

from __future__ import annotations

import asyncio
from typing import Any

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol


class _JoinedWrites:
    """A transport whose writes within one turn of the loop reach the socket together;
    everything else is the transport's own."""

    __slots__ = ("_loop", "_pending", "_transport")

    def __init__(self, transport: asyncio.Transport, loop: asyncio.AbstractEventLoop) -> None:
        self._transport = transport
        self._loop = loop
        self._pending: list[bytes] = []

    def write(self, data: bytes) -> None:
        self._pending.append(data)
        if len(self._pending) > 1:  # a head and its body: both leave now
            self.flush()
        else:  # a head alone, for now: it leaves with its body, or at the end of the turn
            self._loop.call_soon(self.flush)

    def flush(self) -> None:
        """Hand what was written so far to the transport (in one write)."""
        if not self._pending:
            return
        data = b"".join(self._pending) if len(self._pending) > 1 else self._pending[0]
        self._pending.clear()
        if not self._transport.is_closing():
            self._transport.write(data)

    def close(self) -> None:
        self.flush()
        self._transport.close()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._transport, name)


class HttpProtocol(HttpToolsProtocol):
    """HttpToolsProtocol writing each response in one piece (see the module's docstring)."""

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self.transport = _JoinedWrites(transport, self.loop)  # type: ignore[assignment]
