"""Headless Chromium driven over the DevTools protocol, as a person would look at a page:
open it, wait until some text is on it, let it settle, take a screenshot; every URL the
page requested is recorded (to prove nothing came from outside the machine).

Only `websockets` (a viser dependency) and the system's `chromium` are needed.
"""

from __future__ import annotations

import base64
import itertools
import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from websockets.sync.client import connect


def chromium() -> str | None:
    """Path of the system's Chromium, or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


class Page:
    """One tab of a headless Chromium started for it (`with Page() as page:`)."""

    def __init__(self, width: int = 1200, height: int = 800) -> None:
        exe = chromium()
        if exe is None:
            raise RuntimeError("chromium is not installed")
        self._profile = tempfile.TemporaryDirectory(
            prefix="springline-chromium-", ignore_cleanup_errors=True
        )
        self._proc = subprocess.Popen(
            [
                exe,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--hide-scrollbars",
                "--no-first-run",
                "--disable-extensions",
                "--disable-background-networking",
                "--disable-component-update",
                f"--window-size={width},{height}",
                "--remote-debugging-port=0",
                f"--user-data-dir={self._profile.name}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self.requests: list[str] = []
        self._ids = itertools.count(1)
        self._ws = connect(self._page_socket(), max_size=None, open_timeout=30)
        self.call("Network.enable")
        self.call("Page.enable")
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )

    def _page_socket(self) -> str:
        port_file = Path(self._profile.name) / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if port_file.exists() and len(port_file.read_text().split()) >= 2:
                port = port_file.read_text().split()[0]
                import urllib.request

                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list") as r:
                    pages = [t for t in json.load(r) if t.get("type") == "page"]
                if pages:
                    return pages[0]["webSocketDebuggerUrl"]
            time.sleep(0.1)
        raise RuntimeError("chromium did not open its DevTools port")

    def call(self, method: str, timeout: float = 60.0, **params: object) -> dict:
        """Send one DevTools command and return its result (events are recorded)."""
        ident = next(self._ids)
        self._ws.send(json.dumps({"id": ident, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            msg = json.loads(self._ws.recv(timeout=max(deadline - time.monotonic(), 0.01)))
            if msg.get("method") == "Network.requestWillBeSent":
                self.requests.append(msg["params"]["request"]["url"])
            if msg.get("id") == ident:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def goto(self, url: str) -> None:
        """Navigate to `url`."""
        self.call("Page.navigate", url=url)

    def text(self) -> str:
        """The page's visible text."""
        res = self.call(
            "Runtime.evaluate", expression="document.body ? document.body.innerText : ''"
        )
        return str(res.get("result", {}).get("value", ""))

    def wait_for_text(self, needle: str, timeout: float = 60.0) -> None:
        """Wait until `needle` appears in the page's text."""
        deadline = time.monotonic() + timeout
        while needle not in self.text():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{needle!r} never appeared; the page says: {self.text()!r}")
            time.sleep(0.25)

    def click_text(self, label: str) -> None:
        """Click the first button whose text is `label`."""
        js = (
            "(() => { const b = [...document.querySelectorAll('button')]"
            f".find(e => e.innerText.trim() === {json.dumps(label)});"
            " if (!b) return false; b.click(); return true; })()"
        )
        res = self.call("Runtime.evaluate", expression=js)
        if not res.get("result", {}).get("value"):
            raise LookupError(f"no button {label!r}")

    def dismiss_notices(self) -> int:
        """Remove the page's notifications (headless Chromium's "software WebGL" notice), as a
        person would close them before looking; how many there were."""
        js = (
            "(() => { const n = [...document.querySelectorAll('[class*=Notification-root]')];"
            " n.forEach(e => e.remove()); return n.length; })()"
        )
        return int(self.call("Runtime.evaluate", expression=js).get("result", {}).get("value", 0))

    def screenshot(self, path: Path) -> Path:
        """Save a PNG of the viewport to `path`."""
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(data))
        return path

    def close(self) -> None:
        """Stop Chromium and remove its profile."""
        try:
            self._ws.close()
        finally:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
            self._profile.cleanup()

    def __enter__(self) -> Page:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
