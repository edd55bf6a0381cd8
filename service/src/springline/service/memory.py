"""Process memory: resident size, and handing freed heap back to the system (glibc).

glibc's malloc keeps freed memory for reuse, and raises its mmap threshold each time a large
block is freed, so that later large blocks (request bodies, skill documents, solver arrays)
come from the heap and stay there: one large solve left a worker at 418 MB, a front end
creating large skills grew by hundreds of MB. `pin_mmap_threshold` stops that drift (blocks
of 1 MiB and more are mapped and unmapped whole), `trim` returns the heap's free pages.
Elsewhere than glibc both do nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
from typing import Any

M_MMAP_THRESHOLD = -3  # mallopt's parameter number (malloc.h)
MMAP_THRESHOLD = 1 << 20
"""Blocks this large or larger are mapped apart and given back when freed."""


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


def trim() -> None:
    """Give the heap's free pages back to the system."""
    libc = _libc()
    if libc is not None:
        libc.malloc_trim(0)
