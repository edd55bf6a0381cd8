"""Build hooks of springline-engine (the rest of the build is in pyproject.toml).

The repository's recordings (`../data/*.h5`, about 420 KB) are shipped inside the package, in
`springline/engine/examples/recordings/`, so an installed engine finds them with no checkout
beside it: a wheel built from the checkout copies them in (`build_py`), an sdist carries them
in its package tree (`sdist`), and a wheel built from that sdist has them as package data. An
editable install needs no copy (the lookup walks up to the checkout's `data/`).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

RECORDINGS = ("box2.h5", "jaco_box_pushing.h5", "jaco_box_reaching.h5")
PACKAGE_DIR = Path("springline/engine/examples/recordings")
SOURCE = Path(__file__).resolve().parent.parent / "data"


def _copy_recordings(dest: Path) -> None:
    """Copy the recordings into `dest` when the checkout's data/ has them all."""
    if not all((SOURCE / name).is_file() for name in RECORDINGS):
        return  # built from an sdist: the files are in the package tree already
    dest.mkdir(parents=True, exist_ok=True)
    for name in RECORDINGS:
        shutil.copyfile(SOURCE / name, dest / name)


class BuildPy(build_py):
    """build_py, then the recordings into the wheel's package tree (not for editable installs)."""

    def run(self) -> None:
        super().run()
        if not getattr(self, "editable_mode", False):
            _copy_recordings(Path(self.build_lib) / PACKAGE_DIR)


class SDist(sdist):
    """sdist with the recordings in its package tree."""

    def make_release_tree(self, base_dir: str, files: list[str]) -> None:
        super().make_release_tree(base_dir, files)
        _copy_recordings(Path(base_dir) / "src" / PACKAGE_DIR)


setup(cmdclass={"build_py": BuildPy, "sdist": SDist})
