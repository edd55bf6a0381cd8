"""`--zenoh-config`: the file's values, with the explicit mode and endpoints over them."""

from __future__ import annotations

import json
from pathlib import Path

from springline.bridge.zenoh_config import config_from_file


def test_explicit_endpoints_and_mode_override_the_file_and_the_lease_is_short(
    tmp_path: Path,
) -> None:
    path = tmp_path / "z.json5"
    path.write_text(
        '{mode: "client", listen: {endpoints: ["tcp/127.0.0.1:1"]},'
        ' connect: {endpoints: ["tcp/127.0.0.1:2"]}}'
    )
    cfg = config_from_file(path, connect=["tcp/127.0.0.1:3"], mode="peer")
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:1"]  # the file's
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:3"]  # given
    assert json.loads(cfg.get_json("mode")) == "peer"
    assert json.loads(cfg.get_json("transport/link/tx/lease")) == 1000


def test_a_lease_set_in_the_file_is_kept(tmp_path: Path) -> None:
    path = tmp_path / "z.json5"
    path.write_text("{transport: {link: {tx: {lease: 3000}}}}")
    cfg = config_from_file(path)
    assert json.loads(cfg.get_json("transport/link/tx/lease")) == 3000
