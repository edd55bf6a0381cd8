"""Where the authors' recordings are: one lookup, for the examples, the CLI, tests and benches.

The recordings (`box2.h5`, `jaco_box_pushing.h5`, `jaco_box_reaching.h5` and the
`reference/` results; see the folder's README) are never copied into the repository. The
folder is the first of these that holds `box2.h5`:

1. `$SPRINGLINE_DATA`, when set;
2. `shared/data` beside the repository checkout this package is installed from (an
   editable install, as `uv sync` makes: `<checkout>/../shared/data`, where CI puts it);
3. `shared/data` beside the current directory (`../shared/data`), for a checkout whose
   package is installed elsewhere, run from the checkout's root.

`find_data_dir()` answers None when none does; `data_dir()` raises `DataMissing`.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV = "SPRINGLINE_DATA"
MARKER = "box2.h5"
"""A file every data folder holds; the lookup takes the first folder that has it."""


class DataMissing(FileNotFoundError):
    """The recordings folder (`shared/data`) is not where it is looked for."""


def _checkout() -> Path | None:
    """The repository checkout this file lies in (`<root>/engine/src/springline/engine/...`)."""
    here = Path(__file__).resolve()
    root = here.parents[5]
    package = root / "engine" / "src" / "springline" / "engine"
    return root if package.is_dir() and package.resolve() == here.parents[1] else None


def candidates() -> list[Path]:
    """The folders looked in, in order (see the module's docstring)."""
    out = [Path(os.environ[ENV])] if os.environ.get(ENV) else []
    root = _checkout()
    if root is not None:
        out.append(root.parent / "shared" / "data")
    out.append(Path.cwd().parent / "shared" / "data")
    return out


def find_data_dir() -> Path | None:
    """The recordings folder, or None when no candidate holds them."""
    return next((c for c in candidates() if (c / MARKER).is_file()), None)


def data_dir() -> Path:
    """The recordings folder; `DataMissing` (naming where it looked) when it is not found."""
    found = find_data_dir()
    if found is None:
        looked = ", ".join(str(c) for c in candidates())
        raise DataMissing(
            f"the recordings are not found (looked in {looked}): set {ENV} to the folder "
            "holding box2.h5 and jaco_box_pushing.h5 (in CI: ../shared/data beside the checkout)"
        )
    return found


def recording(name: str) -> Path:
    """The path of one file of the recordings folder; `DataMissing` when it is absent."""
    path = data_dir() / name
    if not path.exists():
        raise DataMissing(f"{path} is missing")
    return path
