"""Process memory: resident size, and handing freed heap back to the system (glibc).

glibc's malloc keeps freed memory for reuse, and raises its mmap threshold each time a large
block is freed, so that later large blocks (request bodies, skill documents, solver arrays)
come from the heap and stay there: one large solve left a worker at 418 MB, a front end
creating large skills grew by hundreds of MB. Two policies answer it:

- a solver worker (`pin_mmap_threshold`): blocks of 1 MiB and more are mapped and unmapped
  whole, and `trim` returns the heap's free pages after each answer;
- the front end (`keep_heap_warm` and a `HeapTrimmer`): every block comes from the heap and
  freed pages stay mapped while requests run, since a copy of a 10 MB skill document into
  freshly mapped pages spends ~14 ms in page faults holding the GIL (0.7 ms into warm heap
  pages), which /healthz waited for; once no large request has run for a moment, the
  trimmer hands the free pages back.

Elsewhere than glibc all of these do nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import logging
import os
import threading
import time
from collections.abc import Iterator
from typing import Any

log = logging.getLogger("springline.service.memory")

M_TRIM_THRESHOLD = -1  # mallopt's parameter numbers (malloc.h)
M_MMAP_THRESHOLD = -3
M_ARENA_MAX = -8
MMAP_THRESHOLD = 1 << 20
"""A worker's blocks this large or larger are mapped apart and given back when freed."""
WARM_MMAP_THRESHOLD = 32 << 20
"""The front end's: glibc's largest (HEAP_MAX_SIZE / 2), above the 16 MiB body limit."""
WARM_TRIM_THRESHOLD = 256 << 20
"""Free heap glibc keeps at its top before it shrinks it on its own (the trimmer's to do)."""


def rss_mib() -> float:
    """This process's resident memory in MiB (0 where /proc is missing)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
    except (OSError, ValueError, IndexError):
        return 0.0
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


@functools.cache
def _libc() -> Any:
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
    except OSError:
        return None
    if libc is None or not hasattr(libc, "malloc_trim") or not hasattr(libc, "mallopt"):
        return None  # not glibc
    return libc


def pin_mmap_threshold() -> None:
    """Map every block of `MMAP_THRESHOLD` bytes or more apart, for the process's life."""
    libc = _libc()
    if libc is not None:
        libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)


def keep_heap_warm() -> None:
    """Serve blocks up to `WARM_MMAP_THRESHOLD` from the heap and keep its freed top (the
    front end's policy; a `HeapTrimmer` gives the pages back when quiet). Every thread
    shares the main arena: `malloc_trim` cannot shrink the top of another arena, whose free
    pages would stay resident for good."""
    libc = _libc()
    if libc is not None:
        libc.mallopt(M_ARENA_MAX, 1)
        libc.mallopt(M_MMAP_THRESHOLD, WARM_MMAP_THRESHOLD)
        libc.mallopt(M_TRIM_THRESHOLD, WARM_TRIM_THRESHOLD)


def trim() -> None:
    """Give the heap's free pages back to the system (ctypes releases the GIL meanwhile)."""
    libc = _libc()
    if libc is not None:
        libc.malloc_trim(0)


class Activity:
    """Large requests in flight, and when the last one ended (thread-safe): what tells the
    trimmer the process is quiet."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._running = 0
        self._ended = time.monotonic()

    def begin(self) -> None:
        """One large request starts."""
        with self._lock:
            self._running += 1

    def end(self) -> None:
        """One large request has ended."""
        with self._lock:
            self._running -= 1
            self._ended = time.monotonic()

    @contextlib.contextmanager
    def running(self) -> Iterator[None]:
        """Count the block as one large request."""
        self.begin()
        try:
            yield
        finally:
            self.end()

    def quiet_for(self) -> float:
        """Seconds since the last large request ended (0 while one runs)."""
        with self._lock:
            return 0.0 if self._running else time.monotonic() - self._ended


class HeapTrimmer:
    """A thread that trims the heap once `activity` has been quiet for `settle` seconds and
    the resident size is past the smallest it has been after a trim by `slack` (a share). A
    trim that gives nothing back (what is left is in use) is retried later and later, up to
    every `most` seconds."""

    def __init__(
        self,
        activity: Activity,
        *,
        period: float = 0.2,
        settle: float = 0.4,
        slack: float = 0.05,
        most: float = 30.0,
    ) -> None:
        self.activity = activity
        self.period = period
        self.settle = settle
        self.slack = slack
        self.most = most
        self.trims = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> HeapTrimmer:
        """Start the thread (once)."""
        if self._thread is None and _libc() is not None:
            self._thread = threading.Thread(target=self._run, name="springline-trim", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def _run(self) -> None:
        floor = rss_mib()
        backoff, not_before = self.period, 0.0
        while not self._stop.wait(self.period):
            rss = rss_mib()
            if rss <= floor * (1 + self.slack) + 1 or time.monotonic() < not_before:
                continue
            if self.activity.quiet_for() < self.settle:
                continue
            trim()
            self.trims += 1
            after = rss_mib()
            floor = min(floor, after)
            log.debug("heap trimmed: %.1f -> %.1f MiB", rss, after)
            if rss - after < 1:  # nothing given back: try again later, and later
                backoff = min(2 * backoff, self.most)
                not_before = time.monotonic() + backoff
            else:
                backoff = self.period
