"""Fixtures of the reliability tests: the bridge and mock robot as real processes on loopback.

The helpers are the robot-side tests' (`tests/bridge/bridge_support.py`, put on sys.path here);
every zenoh session is a peer with multicast scouting off and explicit loopback endpoints.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bridge"))
sys.path.insert(0, str(Path(__file__).parent))

from bridge_support import Stack, start_stack_factory


@pytest.fixture(scope="module")
def module_stacks(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., Stack]]:
    """Factory of stacks shared by the tests of one module (cleaned up after the module)."""
    start, cleanup = start_stack_factory(tmp_path_factory.mktemp("stack"))
    try:
        yield start
    finally:
        cleanup()
