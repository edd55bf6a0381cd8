"""Hatch build hook: ship the repository's recordings (`../data/*.h5`) inside the package.

A wheel or sdist built from the checkout carries them in `springline/engine/examples/recordings/`
(about 420 KB), so an installed engine finds them with no checkout beside it. An editable
install needs no copy (the lookup walks up to the checkout's `data/`), and a wheel built from
the sdist has them in its tree already.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

RECORDINGS = ("box2.h5", "jaco_box_pushing.h5", "jaco_box_reaching.h5")
PACKAGE_DIR = "springline/engine/examples/recordings"


class CustomBuildHook(BuildHookInterface):
    """Force-include the recordings when they lie beside the engine's project folder."""

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if version == "editable":
            return
        source = Path(self.root).parent / "data"
        if not all((source / name).is_file() for name in RECORDINGS):
            return  # built from an sdist: the files are in the package tree already
        dest = PACKAGE_DIR if self.target_name == "wheel" else f"src/{PACKAGE_DIR}"
        for name in RECORDINGS:
            build_data["force_include"][str(source / name)] = f"{dest}/{name}"
