"""Export the JSON Schema of every wire model into `schemas/json/` (or check it is current).

Usage: `python -m springline.schemas.export [--check] [DIR]`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pydantic import BaseModel

from . import models_for_export

DEFAULT_DIR = Path(__file__).resolve().parents[3] / "json"

DIALECT = "https://json-schema.org/draft/2020-12/schema"
"""The JSON Schema dialect pydantic generates (`$schema` of every file)."""
ID_BASE = "https://springline.dev/schemas/v1/"
"""`$id` of each file: this base and the file's name (`Problem.json`), so that tools resolve
and cache the schemas by a stable name, as the problem types use `https://springline.dev/`."""


def schema_id(model: type[BaseModel]) -> str:
    """The `$id` of a model's schema file."""
    return f"{ID_BASE}{model.__name__}.json"


def render(model: type[BaseModel]) -> str:
    """The schema text of one model with its `$schema` and `$id`, stable across runs."""
    schema = {"$schema": DIALECT, "$id": schema_id(model), **model.model_json_schema()}
    return json.dumps(schema, indent=2, sort_keys=True) + "\n"


def export(directory: Path) -> dict[Path, str]:
    """The files the export writes: `<ModelName>.json` for each model."""
    return {directory / f"{m.__name__}.json": render(m) for m in models_for_export()}


def stale(directory: Path) -> list[str]:
    """Names of files missing, different or superfluous in `directory`."""
    wanted = export(directory)
    out = [p.name for p, text in wanted.items() if not p.exists() or p.read_text() != text]
    out += [p.name for p in directory.glob("*.json") if p not in wanted]
    return sorted(out)


def main(argv: list[str]) -> int:
    check = "--check" in argv
    rest = [a for a in argv if a != "--check"]
    directory = Path(rest[0]) if rest else DEFAULT_DIR
    if check:
        bad = stale(directory)
        if bad:
            print(f"JSON Schema out of date in {directory}: {', '.join(bad)}", file=sys.stderr)
            print("run: uv run python -m springline.schemas.export", file=sys.stderr)
            return 1
        print(f"JSON Schema current ({len(export(directory))} files)")
        return 0
    directory.mkdir(parents=True, exist_ok=True)
    for p in directory.glob("*.json"):
        p.unlink()
    for path, text in export(directory).items():
        path.write_text(text)
    print(f"wrote {len(export(directory))} schema files to {directory}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
