"""Where the authors' recordings are: one lookup, for the examples, the CLI, tests and benches.

The recordings (`box2.h5`, `jaco_box_pushing.h5`, `jaco_box_reaching.h5`; see `data/README.md`)
ship with the project. A recording is read from the first of these folders that holds it:

1. `$SPRINGLINE_DATA`, when set: then the only folder looked in (a file it lacks is missing,
   not silently taken from elsewhere);
2. `data/` of the repository checkout this package is installed from (an editable install,
   as `uv sync` makes: `<checkout>/data`);
3. `recordings/` beside this module: the copy a wheel of springline-engine carries
   (`engine/setup.py`), so an installed engine needs no checkout;
4. `shared/data` beside the checkout (`<checkout>/../shared/data`), then beside the current
   directory (`../shared/data`): the project's shared reference folder.

The paper's reference answers (`reference/`) are not in the repository: `find_reference_dir()`
looks for them in `$SPRINGLINE_DATA/reference` and then in the two `shared/data` folders.
`find_data_dir()` answers None when no folder holds every recording; `data_dir()` and
`recording()` raise `DataMissing` naming where they looked.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV = "SPRINGLINE_DATA"
RECORDINGS = ("box2.h5", "jaco_box_pushing.h5", "jaco_box_reaching.h5")
"""The files of a complete recordings folder."""
PACKAGED = Path(__file__).resolve().parent / "recordings"
"""Where a wheel install carries the recordings."""


class DataMissing(FileNotFoundError):
    """A recording (or the recordings folder) is not where it is looked for."""


def _checkout() -> Path | None:
    """The repository checkout this file lies in (`<root>/engine/src/springline/engine/...`)."""
    here = Path(__file__).resolve()
    root = here.parents[5]
    package = root / "engine" / "src" / "springline" / "engine"
    return root if package.is_dir() and package.resolve() == here.parents[1] else None


def _shared() -> list[Path]:
    """The shared folders beside the checkout and beside the current directory."""
    root = _checkout()
    out = [root.parent / "shared" / "data"] if root is not None else []
    return [*out, Path.cwd().parent / "shared" / "data"]


def candidates() -> list[Path]:
    """The folders looked in for a recording, in order (see the module's docstring)."""
    if os.environ.get(ENV):
        return [Path(os.environ[ENV])]
    root = _checkout()
    return [*([root / "data"] if root is not None else []), PACKAGED, *_shared()]


def _looked() -> str:
    where = ", ".join(str(c) for c in candidates())
    hint = f"{ENV} is set" if os.environ.get(ENV) else f"set {ENV} to a folder holding them"
    return f"looked in {where}; {hint}"


def find_data_dir() -> Path | None:
    """The first folder holding every recording, or None."""
    return next((c for c in candidates() if all((c / n).is_file() for n in RECORDINGS)), None)


def data_dir() -> Path:
    """The recordings folder; `DataMissing` (naming where it looked) when none is complete."""
    found = find_data_dir()
    if found is None:
        raise DataMissing(f"the recordings {', '.join(RECORDINGS)} are not found ({_looked()})")
    return found


def recording(name: str) -> Path:
    """The path of one recording: the first folder holding it; `DataMissing` when none does."""
    found = next((c / name for c in candidates() if (c / name).is_file()), None)
    if found is None:
        raise DataMissing(f"the recording {name} is not found ({_looked()})")
    return found


def find_reference_dir() -> Path | None:
    """The paper's reference answers (`reference/`, never in the repository), or None."""
    env = [Path(os.environ[ENV])] if os.environ.get(ENV) else []
    return next((c / "reference" for c in [*env, *_shared()] if (c / "reference").is_dir()), None)
