"""The solver processes' fork server, started first thing in a service process.

The fork server imports the engine once (`PRELOAD`); every worker forks from it. Started
before the front end imports its own stack (FastAPI, uvicorn, SQLAlchemy, zenoh), the two
imports run side by side, so the first worker is warm sooner. Standard library only.
"""

from __future__ import annotations

import multiprocessing as mp
from multiprocessing import forkserver
from multiprocessing.context import BaseContext

PRELOAD = ["springline.service.app.operations"]
"""What the fork server imports before forking workers: the engine, numpy and BLAS."""


def context() -> BaseContext:
    """The `forkserver` multiprocessing context, with the engine preloaded."""
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def start() -> None:
    """Start the fork server now (a no-op when it runs already)."""
    context()
    forkserver.ensure_running()
