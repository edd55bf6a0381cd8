"""Write the field tables of docs/api.md from the wire models (or check that they are current).

docs/api.md is prose written by hand around generated tables: each
`<!-- fields: Model -->` ... `<!-- /fields -->` block holds the table of that model's fields
(name, JSON type, default, description), rendered from `springline.schemas`. Run after changing
a wire model; tests/docs/test_api_md.py fails while the document is stale.

Usage: `uv run python scripts/api_doc.py [--check]`.
"""

from __future__ import annotations

import json
import re
import sys
import types
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from springline.schemas import models_for_export

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"
BLOCK = re.compile(r"(<!-- fields: (\w+) -->\n)(.*?)(<!-- /fields -->)", re.S)


def type_name(annotation: Any) -> str:
    """A JSON reading of a Python annotation: `number`, `array of X`, `"a" | "b"`, Model."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Annotated:
        return type_name(args[0])
    if origin is typing.Literal:
        return " \\| ".join(json.dumps(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return " \\| ".join(type_name(a) for a in args)
    if origin in (list, tuple):
        if not args:
            return "array"
        inner = type_name(args[0])
        return f"array of ({inner})" if "\\|" in inner else f"array of {inner}"
    if origin is dict or annotation is dict:
        return "object"
    if annotation is type(None):
        return "null"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return f"[{annotation.__name__}](#{annotation.__name__.lower()})"
    simple = {float: "number", int: "integer", str: "string", bool: "boolean", Any: "any"}
    return simple.get(annotation, getattr(annotation, "__name__", str(annotation)))


def default_text(field: FieldInfo) -> str:
    """`required`, or the default as JSON."""
    if field.is_required():
        return "required"
    factory = field.default_factory
    value = factory() if factory is not None else field.default  # type: ignore[call-arg]
    if value is PydanticUndefined:
        return "required"
    if isinstance(value, BaseModel):
        value = value.model_dump(mode="json", exclude_defaults=True)
    return f"`{json.dumps(value)}`"


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def fields_table(model: type[BaseModel]) -> str:
    """The Markdown table of one model's fields, in declaration order."""
    lines = ["| field | type | default | meaning |", "|---|---|---|---|"]
    for name, field in model.model_fields.items():
        key = field.alias or name
        lines.append(
            f"| `{key}` | {type_name(field.annotation)} | {default_text(field)} | "
            f"{_cell(field.description or '')} |"
        )
    closed = model.model_config.get("extra") == "forbid"
    note = "Unknown fields are refused." if closed else "Unknown fields are ignored."
    return "\n".join(lines) + f"\n\n{note}\n"


def render(text: str) -> str:
    """`text` with every field block regenerated (unknown model names raise KeyError)."""
    models = {m.__name__: m for m in models_for_export()}

    def block(match: re.Match[str]) -> str:
        return match.group(1) + fields_table(models[match.group(2)]) + match.group(4)

    return BLOCK.sub(block, text)


def documented(text: str) -> list[str]:
    """The model names that have a field block, in document order."""
    return [m.group(2) for m in BLOCK.finditer(text)]


def main(argv: list[str]) -> int:
    text = DOC.read_text()
    fresh = render(text)
    if "--check" in argv:
        if fresh != text:
            print(f"{DOC} is stale: run uv run python scripts/api_doc.py", file=sys.stderr)
            return 1
        print(f"{DOC} current ({len(documented(text))} models)")
        return 0
    DOC.write_text(fresh)
    print(f"wrote the field tables of {len(documented(fresh))} models into {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
