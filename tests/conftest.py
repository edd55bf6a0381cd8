"""Puts `tests/` on sys.path for every test folder: the shared helpers in `tests/support/`."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
