"""What an estop sample asks for (bridge/estop.py): the API.md rules and the reset key."""

from __future__ import annotations

import pytest

from springline.bridge.estop import estop_intent


@pytest.mark.parametrize(
    ("payload", "intent"),
    [
        (b"", "latch"),
        (b"{}", "latch"),
        (b'{"source": "operator"}', "latch"),
        (b"not json", "latch"),  # any payload latches
        (b'{"reset": false}', "latch"),
        (b'{"reset": "yes"}', "latch"),  # only true resets
        (b"[1]", "latch"),
        (b'{"reset": true}', "reset"),
    ],
)
def test_the_estop_key_latches_on_anything_but_a_reset(payload: bytes, intent: str) -> None:
    assert estop_intent(False, payload, reset_key_only=False) == intent


def test_with_reset_key_only_a_reset_on_the_estop_key_is_refused_and_the_reset_key_resets() -> None:
    assert estop_intent(False, b'{"reset": true}', reset_key_only=True) == "refused-reset"
    assert estop_intent(False, b"{}", reset_key_only=True) == "latch"
    for only in (False, True):
        assert estop_intent(True, b"", reset_key_only=only) == "reset"
        assert estop_intent(True, b'{"reset": false}', reset_key_only=only) == "reset"
