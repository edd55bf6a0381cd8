"""`springline view` as a person sees it: the command on a free port, the page opened in
headless Chromium, p*(u) computed with the panel's button, a screenshot checked for what
it must show, and every request the page made checked to stay on this machine.

SPRINGLINE_UPDATE_SCREENSHOT=1 also copies the screenshot to docs/img/viewer.png.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import pytest
from support.net import free_port

from springline.viewer import figures

from .browser import Page, chromium
from .problems import box_problem

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(
    chromium() is None, reason="chromium is not installed (apt-get install chromium)"
)


@pytest.fixture(scope="module")
def view_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    path = tmp_path_factory.mktemp("view") / "box.json"
    path.write_text(box_problem().model_dump_json())
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "springline.cli", "view", str(path), "--port", str(port)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        assert proc.stdout is not None
        for line in proc.stdout:
            if "Ctrl-C" in line:
                break
            assert time.monotonic() < deadline, "springline view did not start"
        else:
            pytest.fail(f"springline view exited with {proc.wait()}")
        yield f"http://127.0.0.1:{port}/"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="module")
def looked_at(view_url: str, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Page]:
    """Open the page, wait for the panel, press "Compute p*(u)", screenshot."""
    shot = tmp_path_factory.mktemp("shot") / "viewer.png"
    with Page(1200, 800) as page:
        page.goto(view_url)
        page.wait_for_text("critical nodes")
        page.click_text("Compute p*(u)")
        page.wait_for_text("u_upper =")
        time.sleep(3.0)  # the scene's fade-in and the plot image
        page.dismiss_notices()
        page.screenshot(shot)
    if os.environ.get("SPRINGLINE_UPDATE_SCREENSHOT"):
        shutil.copyfile(shot, ROOT / "docs" / "img" / "viewer.png")
    return shot, page


def _pixels(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).reshape(-1, 3).astype(int)


def _count_near(px: np.ndarray, colour: np.ndarray, tol: int = 12) -> int:
    return int(np.sum(np.all(np.abs(px - colour) <= tol, axis=1)))


def test_the_page_is_drawn(looked_at: tuple[Path, Page]) -> None:
    shot, _ = looked_at
    px = _pixels(shot)
    assert len(np.unique(px, axis=0)) > 300, "the screenshot is nearly blank"
    assert np.mean(np.all(px > 245, axis=1)) < 0.97, "nothing but background"


def test_the_confidence_colours_are_on_the_screen(looked_at: tuple[Path, Page]) -> None:
    shot, _ = looked_at
    px = _pixels(shot)
    # Critical nodes carry sigma_s = 0.5, the pinned start confidence 1: both colours,
    # the red of the critical markers, and the grey of free nodes must be visible.
    for conf in (0.5, 1.0):
        colour = figures.confidence_colours(np.array([conf]))[0].astype(int)
        assert _count_near(px, colour) > 30, f"confidence {conf} colour {colour} missing"
    reddish = (px[:, 0] > 200) & (px[:, 0] - px[:, 1] > 80) & (px[:, 0] - px[:, 2] > 80)
    assert np.sum(reddish) > 300, "no critical marker"
    assert _count_near(px, figures.FREE.astype(int), tol=6) > 100, "no free node"


def test_the_sweep_chart_is_drawn(looked_at: tuple[Path, Page]) -> None:
    """After "Compute p*(u)": the panel's uPlot chart draws p*(u) (blue) and its lower
    bound (orange, dashed) in their colours."""
    shot, _ = looked_at
    px = _pixels(shot)
    assert _count_near(px, np.array([31, 119, 180]), tol=20) > 80, "no p*(u) curve"
    assert _count_near(px, np.array([255, 127, 14]), tol=25) > 40, "no lower bound"


def test_nothing_is_fetched_from_outside(looked_at: tuple[Path, Page]) -> None:
    _, page = looked_at
    assert page.requests, "no request was recorded"
    outside = [
        u
        for u in page.requests
        if urlsplit(u).scheme not in ("data", "blob", "about")
        and urlsplit(u).hostname not in ("127.0.0.1", "localhost")
    ]
    assert not outside, f"the page fetched from outside the machine: {outside}"
