"""Requests whose client goes away are abandoned: their solves stop and free their worker.

After the body has been read, the ASGI `receive` has nothing more to say but the client's
disconnect (`http.disconnect`); a route waits for that beside its work and, if the client
leaves first, abandons the work (`SolverPool.abandon`, through a cancelled `solve` or an
`Abandonable` scope) instead of finishing a result no one will read.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import TypeVar

from fastapi import Request

T = TypeVar("T")


async def disconnected(request: Request) -> None:
    """Return once the client of `request` has disconnected (call after reading the body)."""
    while True:
        message = await request.receive()
        if message["type"] == "http.disconnect":
            return


async def unless_abandoned(
    request: Request, work: Awaitable[T], on_abandon: Callable[[], None] | None = None
) -> T:
    """The result of `work`, or, when the client disconnects first: `on_abandon()` is called,
    `work` is cancelled (a `solve` abandons its request) and then awaited for the outcome it
    ends with (blocking work told by `on_abandon` returns its abandoned outcome at once)."""
    task = asyncio.ensure_future(work)
    watch = asyncio.ensure_future(disconnected(request))
    try:
        await asyncio.wait({task, watch}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        watch.cancel()
    if task.done():
        return task.result()
    if on_abandon is not None:
        on_abandon()
        return await task
    task.cancel()
    try:
        return await task
    except asyncio.CancelledError:
        raise ClientGone from None


class ClientGone(Exception):
    """The client disconnected before its answer was ready (answered 499 to no one)."""
