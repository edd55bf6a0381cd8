"""`springline view --replay FILE` as a person sees it: the command on a free port, the page
in headless Chromium, "Play" pressed, the replay watched to its end, a screenshot checked
for the arm and both tool paths.

SPRINGLINE_UPDATE_SCREENSHOT=1 also copies the screenshot to docs/img/replay.png.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from springline.viewer.motion import EXECUTED_COLOUR, PLANNED_COLOUR
from springline.viewer.robot import LINK_COLOUR

from .browser import Page, chromium
from .motion_support import free_port, make_recording

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(
    chromium() is None, reason="chromium is not installed (apt-get install chromium)"
)


@pytest.fixture(scope="module")
def replay_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    recording = make_recording(tmp_path_factory.mktemp("rec") / "arc.mcap").path
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "springline.cli", "view", f"--replay={recording}", f"--port={port}"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            if "Ctrl-C" in line:
                break
        else:
            pytest.fail(f"springline view --replay exited with {proc.wait()}")
        yield f"http://127.0.0.1:{port}/"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _pixels(path: Path) -> np.ndarray:
    """The scene's pixels in HSV (0..255): left of the GUI panel, below the browser's WebGL
    notice, above the orientation gizmo."""
    from PIL import Image

    img = np.asarray(Image.open(path).convert("RGB").convert("HSV")).astype(int)
    return img[170:740, 80:850].reshape(-1, 3)


def _near(px: np.ndarray, colour: tuple[int, int, int]) -> int:
    """Pixels of `colour`'s hue (within 6 %), saturated: the page's lighting and its fade-in
    change brightness and saturation, not hue; the tool triad's pure red, green and blue and
    the black nodes stay out."""
    from PIL import Image

    hue = int(np.asarray(Image.new("RGB", (1, 1), colour).convert("HSV"))[0, 0, 0])
    d = np.abs(px[:, 0] - hue)
    return int(np.sum((np.minimum(d, 256 - d) <= 15) & (px[:, 1] > 60) & (px[:, 2] > 60)))


def test_play_shows_the_arm_and_both_tool_paths(replay_url: str, tmp_path: Path) -> None:
    start, end = tmp_path / "start.png", tmp_path / "replay.png"
    with Page(1200, 800) as page:
        page.goto(replay_url)
        page.wait_for_text("Springline replay")
        time.sleep(6.0)  # the scene's fade-in
        page.dismiss_notices()
        page.screenshot(start)
        page.click_text("Play")
        page.wait_for_text("done", timeout=60)
        time.sleep(1.5)
        page.dismiss_notices()
        page.screenshot(end)
    if os.environ.get("SPRINGLINE_UPDATE_SCREENSHOT"):
        shutil.copyfile(end, ROOT / "docs" / "img" / "replay.png")
    before, after = _pixels(start), _pixels(end)
    assert _near(before, LINK_COLOUR) > 1000 and _near(after, LINK_COLOUR) > 1000, "no arm"
    assert _near(before, PLANNED_COLOUR) > 100, "no planned tool path"
    assert _near(after, PLANNED_COLOUR) > 100, "the executed path hides the planned one"
    assert _near(after, EXECUTED_COLOUR) > 100, "no executed tool path"
    assert _near(before, EXECUTED_COLOUR) < _near(after, EXECUTED_COLOUR) / 4, (
        "the executed path did not grow while playing"
    )
