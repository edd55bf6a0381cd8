"""Which service module may import which: the front ends sit on the pool and the
application layer, and nothing below them imports a front end or the runtime."""

from __future__ import annotations

import ast
from pathlib import Path

import springline.service as service

ROOT = Path(service.__file__).parent


def _imports(module: str) -> set[str]:
    """The service modules `module` (a path under the package, without .py) imports."""
    path = ROOT / f"{module}.py"
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = Path(module).parent.parts[: len(Path(module).parent.parts) - node.level + 1]
            target = "/".join([*base, *(node.module or "").split(".")]).strip("/")
            found.add(target)
            found.update(f"{target}/{a.name}".strip("/") for a in node.names)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
            "springline.service."
        ):
            found.add(node.module.removeprefix("springline.service.").replace(".", "/"))
    return found


def test_the_zenoh_front_end_does_not_reach_into_the_runtime() -> None:
    assert "runtime" not in _imports("zenoh_front")


def test_the_pool_and_its_workers_know_no_front_end() -> None:
    for module in ("pool", "worker"):
        imported = _imports(module)
        assert not {"runtime", "zenoh_front", "http"} & {i.split("/")[0] for i in imported}
