"""The command lines of `springline view` and `springline record`: a wrong combination exits 2
with a sentence naming the options, before anything is served or recorded."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


def springline(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "springline.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("args", "says"),
    [
        ((), "nothing to show"),
        (("--replay", "a.mcap", "--live", "jaco2"), "--replay and --live"),
        (("p.json", "--service", "http://127.0.0.1:1"), "FILE and --service"),
        (("--service", "http://127.0.0.1:1", "--skill", "s"), "--service needs --skill"),
        (("--live", "jaco2", "--levels", "a,b"), "--levels"),
    ],
)
def test_view_refuses_a_wrong_combination(args: tuple[str, ...], says: str) -> None:
    done = springline("view", *args)
    assert done.returncode == 2
    assert says in done.stderr


def test_record_refuses_a_bad_mode_and_an_unwritable_file(tmp_path: Path) -> None:
    done = springline("record", "--out", str(tmp_path), "--mode", "router")
    assert done.returncode == 2 and "--mode" in done.stderr
    blocked = tmp_path / "file"
    blocked.write_text("")
    done = springline("record", "--out", str(blocked / "x.mcap"), "--listen", "tcp/127.0.0.1:0")
    assert done.returncode == 2 and "cannot write" in done.stderr
    assert not list(tmp_path.glob("*.mcap"))
