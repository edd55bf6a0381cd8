"""The engine's public surface: `springline.engine.__all__` and `springline.engine.qp.__all__`
are guarded (a name that appears or disappears without the lists changing fails here), and
the service, the CLI and the bridge import only the engine's public names."""

from __future__ import annotations

import ast
import types
from pathlib import Path

import springline.engine as engine
import springline.engine.qp as qp

REPO = Path(__file__).resolve().parents[2]

EXPECTED = {
    "EngineError", "IllConditionedError", "InfeasibleError", "InvalidProblemError",
    "Progress", "SolverFailedError", "SolverTimeoutError", "family", "sensitivity", "solve",
}  # fmt: skip
EXPECTED_QP = {
    "INF", "KKT_TOL", "QP", "ActiveSet", "FlatBlocks", "L1Block", "NodeLayout", "QPResult",
    "Start", "StartFailed", "Started", "kkt_residual",
}  # fmt: skip
# the engine's public subpackages besides its names: the QP and the paper's example problems
PUBLIC_SUBPACKAGES = {"springline.engine.qp", "springline.engine.examples"}


def _public(module: types.ModuleType) -> set[str]:
    """Names a module offers that are neither private nor its own submodules."""
    return {
        name
        for name, value in vars(module).items()
        if not name.startswith("_") and not isinstance(value, types.ModuleType)
    }


def test_engine_names_are_guarded() -> None:
    assert set(engine.__all__) == EXPECTED
    assert _public(engine) == EXPECTED
    for name in engine.__all__:
        assert getattr(engine, name) is not None


def test_qp_names_are_guarded() -> None:
    assert set(qp.__all__) == EXPECTED_QP
    assert _public(qp) == EXPECTED_QP


def _engine_imports(path: Path) -> list[tuple[str, str]]:
    """(module, name) of every import of the engine in one source file."""
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            if node.module == "springline":
                out += [("springline", a.name) for a in node.names if a.name == "engine"]
            elif node.module.startswith("springline.engine"):
                out += [(node.module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, "") for a in node.names if a.name.startswith("springline.engine")]
    return out


def _attribute_uses(path: Path) -> set[str]:
    """Attributes read from a name `engine` (`engine.solve`, ...) in one source file."""
    tree = ast.parse(path.read_text(), str(path))
    return {
        node.attr
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and node.value.id == "engine"
    }


def test_front_ends_use_only_public_engine_names() -> None:
    roots = [REPO / "service" / "src", REPO / "src", REPO / "bridge" / "src"]
    files = [f for r in roots for f in r.rglob("*.py")]
    assert files
    bad = []
    for f in files:
        for module, name in _engine_imports(f):
            if module == "springline.engine" and name not in EXPECTED:
                bad.append(f"{f}: from springline.engine import {name}")
            elif (
                module != "springline.engine"
                and module not in ("springline",)
                and not any(module == p or module.startswith(p + ".") for p in PUBLIC_SUBPACKAGES)
            ):
                bad.append(f"{f}: {module}")
        if ("springline", "engine") in _engine_imports(f):
            extra = _attribute_uses(f) - EXPECTED
            if extra:
                bad.append(f"{f}: engine.{', engine.'.join(sorted(extra))}")
    assert not bad, "\n".join(bad)
