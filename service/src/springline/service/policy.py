"""Process policy for the service's engine calls: one BLAS thread, the collector paused.

The engine (`springline.engine`) is pure and leaves process-wide state alone; the service
decides how its processes run it. Every engine verb behind `app.operations` (what the
solver pool's worker processes and the CLI's `solve`, `sensitivity` and `family` run) is
wrapped in `single_threaded`.
"""

from __future__ import annotations

import functools
import gc
import threading
from collections.abc import Callable
from typing import TypeVar

from threadpoolctl import ThreadpoolController

F = TypeVar("F", bound=Callable)


def single_threaded(fn: F) -> F:
    """Run with one BLAS thread: the engine's systems are small and banded, and a threaded
    BLAS competing for two cores with the solver (or a worker pool) is many times slower.
    The cyclic garbage collector waits until the call returns (see `_gc_paused`)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _blas().limit(limits=1, user_api="blas"), _gc_paused:
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


class _CollectorPause:
    """Pauses the cyclic garbage collector for the length of engine calls. A call allocates
    thousands of short-lived containers (result documents) that reference counting frees;
    left on, the collector keeps re-scanning the whole heap for cycles, which made small
    calls ~30% slower and stalled about one call in 15 by 30-40 ms. Collection resumes when
    the last concurrent call returns (if it was on before); cycles are collected then."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._calls = 0
        self._was_enabled = False

    def __enter__(self) -> None:
        with self._lock:
            if self._calls == 0:
                self._was_enabled = gc.isenabled()
                gc.disable()
            self._calls += 1

    def __exit__(self, *exc: object) -> None:
        with self._lock:
            self._calls -= 1
            if self._calls == 0 and self._was_enabled:
                gc.enable()


_gc_paused = _CollectorPause()


@functools.cache
def _blas() -> ThreadpoolController:
    """The process's thread pools, inspected once (inspection costs a fraction of a ms)."""
    return ThreadpoolController()
