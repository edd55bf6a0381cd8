"""Pin the whole resolution by name and version in the root pyproject.toml.

uv.lock records index and download addresses, so it stays out of git; this script
reads it (run `uv lock` first) and writes every package's version into
`[tool.uv] constraint-dependencies`, which reproduces the resolution by name alone.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORKSPACE = {
    "springline",
    "springline-schemas",
    "springline-engine",
    "springline-service",
    "springline-bridge",
    "springline-client",
}


def _pin(package: dict) -> str:
    """`name==version`, with the environment marker when the lock forks on one."""
    markers = package.get("resolution-markers", [])
    marker = f"; {' or '.join(markers)}" if markers else ""
    return f"{package['name']}=={package['version']}{marker}"


def main() -> int:
    lock = tomllib.loads((ROOT / "uv.lock").read_text())
    pins = sorted(_pin(p) for p in lock["package"] if p["name"] not in WORKSPACE and "version" in p)
    body = "".join(f'    "{pin}",\n' for pin in pins)
    text = (ROOT / "pyproject.toml").read_text()
    new, n = re.subn(
        r"constraint-dependencies = \[\n.*?\]",
        f"constraint-dependencies = [\n{body}]",
        text,
        flags=re.S,
    )
    if n != 1:
        print("constraint-dependencies block not found", file=sys.stderr)
        return 1
    (ROOT / "pyproject.toml").write_text(new)
    print(f"pinned {len(pins)} packages")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
