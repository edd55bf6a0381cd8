"""Fixtures for the robot-side tests: recordings, free ports, hermetic zenoh, real processes.

Every zenoh session here is a peer with multicast scouting off and explicit
`tcp/127.0.0.1:<free port>` endpoints; the bridge and the mock robot run as their own
processes (the `springline` CLI) and are always stopped, killed if need be, at the end.
Helpers shared by the test modules live in `bridge_support.py` (put on sys.path here).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from bridge_support import (
    RECORDINGS,
    Recording,
    Stack,
    read_recording,
    start_stack_factory,
)
from bridge_support import module_stacks as module_stacks  # the shared fixture


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The recordings folder (the repository's `data/`, or `$SPRINGLINE_DATA`:
    `springline.engine.examples.data_dir`); they ship with the project, so nothing skips."""
    from springline.engine.examples import data_dir as find

    return find()


@pytest.fixture(scope="session")
def recordings(data_dir: Path) -> list[Recording]:
    """Both Jaco2 recordings (659 samples in all)."""
    return [read_recording(data_dir / name) for name in RECORDINGS]


@pytest.fixture(scope="session")
def box_opening(recordings: list[Recording]) -> tuple[np.ndarray, np.ndarray]:
    """The box-opening demonstration reduced to 50 nodes (as the paper does) and its start q.

    Stands in for its reproduction: the tool path the bridge is asked to execute.
    """
    from springline.engine.examples import douglas_peucker

    rec = recordings[0]
    return rec.positions[douglas_peucker(rec.positions, 50)], rec.joints[0]


@pytest.fixture
def start_stack(tmp_path: Path) -> Iterator[Callable[..., Stack]]:
    """Factory: start a bridge (and a mock robot) on fresh ports; everything is cleaned up."""
    start, cleanup = start_stack_factory(tmp_path)
    try:
        yield start
    finally:
        cleanup()
