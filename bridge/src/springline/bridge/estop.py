"""What an emergency-stop sample asks for: latch, reset, or a reset refused by policy.

Any payload on `.../estop` latches the stop and `{"reset": true}` there clears it (API.md).
`.../estop/reset` clears it too, with any payload: a key of its own, so that zenoh access
control can let everyone stop the arm and only operators restart it. With `reset_key_only`
(the access-controlled deployment) a reset sent on `.../estop` is refused, not obeyed.
"""

from __future__ import annotations

import json
from typing import Literal

EstopIntent = Literal["latch", "reset", "refused-reset"]

RESET_KEY_ONLY_REFUSAL = (
    "estop reset refused: this robot takes resets only on its estop/reset key "
    "(--estop-reset-key-only)"
)


def estop_intent(on_reset_key: bool, payload: bytes, reset_key_only: bool) -> EstopIntent:
    """The intent of one sample on `.../estop` (or on `.../estop/reset` when `on_reset_key`)."""
    if on_reset_key:
        return "reset"
    try:
        body = json.loads(payload or b"{}")
    except ValueError:
        return "latch"  # any payload latches
    if isinstance(body, dict) and body.get("reset") is True:
        return "refused-reset" if reset_key_only else "reset"
    return "latch"
