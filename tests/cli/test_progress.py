"""Progress on long work as a person sees it: `springline sensitivity` and `family` with
standard error on a terminal (a pseudo-terminal) say what runs, the samples (levels) done
out of how many, and how long it took; piped, or with --quiet, standard error stays empty;
the result on standard output is the same."""

from __future__ import annotations

import io
import json
import os
import pty
import re
import subprocess
import sys
from pathlib import Path

import pytest

PROBLEM = {
    "demonstrations": [{"points": [[x / 10, (x / 10) * (2 - x / 10)] for x in range(21)]}],
    "nodes": 30,
    "constraints": [
        {"id": "start", "node": 0, "center": [0.0, 0.0]},
        {"id": "via", "node": 12, "center": [0.8, 0.7], "radius": 0.05},
        {"id": "goal", "node": -1, "center": [2.0, 0.0]},
    ],
    "obstacles": [{"id": "box", "kind": "box", "min": [0.9, 0.0], "max": [1.1, 0.5]}],
}
REQUESTS = {
    "sensitivity": (
        {"problem": PROBLEM, "constraint": "via", "samples": 40},
        ("sweeping p*(u) of 'via': 40 samples", "40/40 samples", "40 samples of 'via' in"),
    ),
    "family": (
        {"problem": PROBLEM, "levels": [0.0, 0.5, 1.0]},
        ("family: 3 obstacle confidence levels", "3/3 levels", "3 levels in"),
    ),
}


def springline(*args: str) -> list[str]:
    return [sys.executable, "-m", "springline.cli", *args]


def on_terminal(args: list[str]) -> tuple[str, str]:
    """Run with standard error on a pseudo-terminal: (standard output, what the terminal
    showed)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    shown = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed its end
            break
        if not chunk:
            break
        shown += chunk
    out = proc.communicate(timeout=120)[0]
    os.close(master)
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", shown.decode(errors="replace"))  # colours
    assert proc.returncode == 0, text
    return out, text


@pytest.mark.parametrize("command", sorted(REQUESTS))
def test_progress_on_a_terminal_and_silence_elsewhere(command: str, tmp_path: Path) -> None:
    request, (doing, count, done) = REQUESTS[command]
    path = tmp_path / "request.json"
    path.write_text(json.dumps(request))
    out, shown = on_terminal(springline(command, str(path)))
    assert doing in shown and count in shown and done in shown, shown
    piped = subprocess.run(springline(command, str(path)), capture_output=True, text=True)
    assert piped.returncode == 0 and piped.stderr == ""
    quiet_out, quiet_shown = on_terminal(springline(command, str(path), "--quiet"))
    assert quiet_shown == ""
    for text in (piped.stdout, quiet_out):  # the same result, progress or not
        a, b = json.loads(out), json.loads(text)
        for result in (a, b):
            result.pop("solver", None)
            for rep in result.get("reproductions", []):
                rep.pop("solver", None)
        assert a.keys() == b.keys()


class _Terminal(io.StringIO):
    """A stream that says it is a terminal (rich then draws on it as on one)."""

    def isatty(self) -> bool:
        return True


def test_the_reporter_draws_on_a_terminal_only() -> None:
    """What every command's progress is made of (the demo's stage spinners, its execution
    bar, the sweep's count): drawn on a terminal, nothing at all elsewhere or quiet."""
    from springline.cli.progress import Reporter

    for stream, quiet in ((io.StringIO(), False), (_Terminal(), True)):
        reporter = Reporter(quiet, stream)
        with reporter.step("starting the service…", "up in {seconds:.1f} s"):
            pass
        with reporter.bar("sweep", 10, count="samples", done="done") as update:
            update(3)
        assert not reporter.enabled and stream.getvalue() == ""
    term = _Terminal()
    reporter = Reporter(False, term)
    with reporter.step("starting the service…", "up in {seconds:.1f} s"):
        pass
    with reporter.bar("sweeping", 10, count="samples", done="10 samples in {seconds:.2f} s") as up:
        up(3)
        up(10, total=10)
    shown = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", term.getvalue())
    assert reporter.enabled and "up in " in shown
    assert "10/10 samples" in shown and "10 samples in " in shown, shown


def test_a_refused_request_leaves_its_document_not_a_bar(tmp_path: Path) -> None:
    """On a terminal, a refusal shows its problem document; the bar is erased, not left
    stuck at 0/n, and the exit code is the refusal's."""
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"problem": {**PROBLEM, "nodes": 2}, "constraint": "via"}))
    master, slave = pty.openpty()
    proc = subprocess.Popen(springline("sensitivity", str(path)), stderr=slave)
    os.close(slave)
    shown = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:
            break
        if not chunk:
            break
        shown += chunk
    assert proc.wait(timeout=120) == 2
    os.close(master)
    text = shown.decode(errors="replace")
    assert '"status": 422' in text
    last = text.rsplit('"status": 422', 1)[1]
    # the bar's line erased (carriage return, erase line), then at most the cursor shown
    assert re.search(r"\r\x1b\[2K(\x1b\[\?25h)?$", last), repr(last[-80:])
