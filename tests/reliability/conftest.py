"""Fixtures of the reliability tests: the bridge and mock robot as real processes on loopback.

The helpers are the robot-side tests' (`tests/bridge/bridge_support.py`, put on sys.path here);
every zenoh session is a peer with multicast scouting off and explicit loopback endpoints.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bridge"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))  # service_support
sys.path.insert(0, str(Path(__file__).parent))

from bridge_support import module_stacks as module_stacks  # the shared fixture
