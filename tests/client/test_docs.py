"""docs/sdk.md: every python block runs, in order, against a real service."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from service_support import ServiceProcess

GUIDE = Path(__file__).resolve().parents[2] / "docs" / "sdk.md"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", GUIDE.read_text(), flags=re.S)


def test_guide_has_examples() -> None:
    assert len(_blocks()) >= 5


def test_guide_examples_run(sdk_service: ServiceProcess, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SPRINGLINE_URL", sdk_service.url)
    monkeypatch.setenv("SPRINGLINE_ZENOH", sdk_service.zenoh_endpoint)
    namespace: dict[str, object] = {"__name__": "sdk_guide"}
    for i, block in enumerate(_blocks()):
        code = compile(block, f"{GUIDE.name}[block {i}]", "exec")
        exec(code, namespace)
