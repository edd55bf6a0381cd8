"""docs/api.md is the wire contract as the code has it: it fails here when the two drift.

Checked against the code: the generated field tables (scripts/api_doc.py), the operations,
the REST routes, the zenoh key expressions the service and the bridge declare, every problem
kind any package raises, every CLI exit code; the JSON examples validate against their models
and name no field a model lacks, and no field-like name in the text is unknown.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import re
import typing
from pathlib import Path
from typing import Any

import pytest
from pydantic import BaseModel

from springline.schemas import models_for_export
from springline.schemas.operations import OPERATION_MODELS, OPERATION_NAMES

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "api.md"
TEXT = DOC.read_text()
SOURCES = ["schemas/src", "service/src", "bridge/src", "clients/python/src", "src"]
MODELS = {m.__name__: m for m in models_for_export()}


def _api_doc():
    spec = importlib.util.spec_from_file_location("api_doc", ROOT / "scripts" / "api_doc.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _section(title: str) -> str:
    """The text under the heading `title` up to the next heading of the same or higher level."""
    m = re.search(rf"^(#+) {re.escape(title)}\n", TEXT, flags=re.M)
    assert m, f"docs/api.md has no heading {title!r}"
    level = len(m.group(1))
    rest = TEXT[m.end() :]
    end = re.search(rf"^#{{1,{level}}} ", rest, flags=re.M)
    return rest[: end.start()] if end else rest


def _rows(section: str) -> list[list[str]]:
    """The cells of every table row of `section` (header and rule rows left out)."""
    out = []
    for line in section.splitlines():
        if line.startswith("|") and not line.startswith("|---"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            out.append(cells)
    return [r for r in out[1:] if r] if out else []


def _ticked(cell: str) -> list[str]:
    return re.findall(r"`([^`]+)`", cell)


# ----------------------------------------------------------------------------- the messages


def test_field_tables_are_generated_from_the_models() -> None:
    api_doc = _api_doc()
    assert api_doc.render(TEXT) == TEXT, "stale: run uv run python scripts/api_doc.py"
    documented = api_doc.documented(TEXT)
    assert sorted(documented) == sorted(MODELS), "every wire model has exactly one table"
    assert len(documented) == len(set(documented))


def test_every_top_level_field_is_in_its_models_table() -> None:
    for name, model in MODELS.items():
        block = re.search(rf"<!-- fields: {name} -->\n(.*?)<!-- /fields -->", TEXT, re.S)
        assert block, name
        listed = [_ticked(r[0])[0] for r in _rows(block.group(1)) if _ticked(r[0])]
        fields = [f.alias or n for n, f in model.model_fields.items()]
        assert listed == fields, name


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for a in typing.get_args(annotation) for m in _models_in(a)]


def _unknown(model: type[BaseModel], data: Any, at: str) -> list[str]:
    """Keys of `data` (recursively) that `model` has no field for."""
    if not isinstance(data, dict):
        return []
    fields = {f.alias or n: f for n, f in model.model_fields.items()}
    out = []
    for key, value in data.items():
        if key not in fields:
            out.append(f"{at}.{key}")
            continue
        candidates = _models_in(fields[key].annotation)
        items = value if isinstance(value, list) else [value]
        for i, item in enumerate(items):
            if isinstance(item, dict) and candidates:
                tries = [_unknown(c, item, f"{at}.{key}[{i}]") for c in candidates]
                out += min(tries, key=len)
    return out


EXAMPLES = re.findall(r"<!-- example: (\w+) -->\n```json\n(.*?)```", TEXT, re.S)


def test_there_are_examples() -> None:
    assert {"Problem", "Reproduction", "ExecuteRequest", "ProblemDocument"} <= {
        name for name, _ in EXAMPLES
    }


@pytest.mark.parametrize(("name", "body"), EXAMPLES, ids=[n for n, _ in EXAMPLES])
def test_examples_validate_and_name_only_real_fields(name: str, body: str) -> None:
    model = MODELS[name]
    data = json.loads(body)
    model.model_validate(data)
    assert _unknown(model, data, name) == []


def _field_names() -> set[str]:
    return {f.alias or n for m in MODELS.values() for n, f in m.model_fields.items()}


def test_no_field_like_name_in_the_text_is_unknown() -> None:
    """Every backticked snake_case name is a field of a model, a key or a query parameter."""
    from springline.bridge import keys

    known = _field_names() | {v for k, v in vars(keys).items() if k.isupper()}
    known |= {"idempotency_key", "reply_err"}  # a query parameter, the zenoh error reply
    named = set(re.findall(r"`([a-z][a-z0-9]*(?:_[a-z0-9]+)+)`", TEXT))
    assert named - known == set()


# ----------------------------------------------------------------------------- operations


def test_every_operation_is_documented_on_every_transport() -> None:
    rows = {_ticked(r[0])[0]: r for r in _rows(_section("Operations")) if _ticked(r[0])}
    assert sorted(rows) == sorted(OPERATION_NAMES)
    for name in OPERATION_NAMES:
        models = OPERATION_MODELS[name]
        row = " | ".join(rows[name])
        assert f"[{models.request.__name__}]" in row and f"[{models.result.__name__}]" in row
        assert f"`POST /v1/{name}`" in row and f"`springline/v1/{name}`" in row


def test_every_rest_route_is_documented() -> None:
    import springline.service.http.skills  # noqa: F401  (registers the skill routes)
    from springline.service.http.routes import health, v1

    routes = {
        f"{method} {route.path}"
        for route in [*v1.routes, *health.routes]
        for method in getattr(route, "methods", None) or ()
    }
    documented = {t for r in _rows(_section("REST")) for t in _ticked(r[0])}
    assert routes == documented


# ----------------------------------------------------------------------------- key expressions


def _declared_fstrings(source: str) -> list[tuple[str, str]]:
    """(base name, rest) of each f-string key `f"{base}/rest"` passed to a `declare_*` call
    or to a session's `put` (a publication without a declared publisher)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if not (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and (node.func.attr.startswith("declare_") or node.func.attr == "put")
            and node.args
            and isinstance(node.args[0], ast.JoinedStr)
        ):
            continue
        text = "".join(
            v.value if isinstance(v, ast.Constant) else "{" + ast.unparse(v.value) + "}"
            for v in node.args[0].values
        )
        m = re.fullmatch(r"\{(\w+)\}/(.+)", text)
        if m:
            out.append((m.group(1), m.group(2)))
    return out


def _declared_keys() -> set[str]:
    """The key expressions the code declares, with the page's placeholders."""
    from springline.bridge import keys

    prefix = keys.PREFIX
    out = {f"{prefix}/{op}" for op in OPERATION_NAMES}
    out |= {f"{prefix}/instances/<instance>/{op}" for op in OPERATION_NAMES}
    names = [v for k, v in vars(keys).items() if k.isupper() and k != "PREFIX"]
    out |= {keys.robot_key("<robot>", n) for n in names}
    out |= {keys.alive_key(role, "<robot>") for role in ("bridge", "robot")}
    out.add(keys.skill_reproduction_key("<skill>", "<reproduction_id>"))
    # what the service's zenoh front end declares: f"{PREFIX}/...", f"{base}/...", f"{mine}/..."
    source = (ROOT / "service/src/springline/service/zenoh_front.py").read_text()
    for base, suffix in _declared_fstrings(source):
        suffix = suffix.replace("{self.instance}", "<instance>").replace("{skill_id}", "<skill>")
        if "{" in suffix:  # the operations, by name: above
            continue
        if base in ("PREFIX", "base"):
            out.add(f"{prefix}/{suffix}")
        if base in ("mine", "base"):
            out.add(f"{prefix}/instances/<instance>/{suffix}")
    for verb in set(re.findall(r'verb == "(\w+)"', source)):
        out.add(f"{prefix}/skills/<skill>/{verb}")
    return out


def test_every_key_expression_is_documented() -> None:
    declared = _declared_keys()
    assert len(declared) > 20
    documented = {t for r in _rows(_section("Key expressions (zenoh)")) for t in _ticked(r[0])}
    assert declared - documented == set(), "declared in the code, missing from docs/api.md"
    # nothing documented that nobody declares (the skill store's sub-keys are served by
    # `skills/**`)
    served = declared | {"springline/v1/skills", "springline/v1/skills/<skill>"}
    assert documented - served == set(), "in docs/api.md, declared nowhere"


# ----------------------------------------------------------------------------- errors


def _raised_kinds() -> set[str]:
    """Every problem kind the packages raise: `TYPE_BASE + "<kind>"` and the literal first
    argument of `problem(...)`, `problem_document(...)`, `_refuse(...)`, the planner's kinds."""
    from springline.bridge.planner import PLANNING_TITLES

    kinds = set(PLANNING_TITLES)
    for base in SOURCES:
        for path in (ROOT / base).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if (
                    isinstance(node, ast.BinOp)
                    and isinstance(node.op, ast.Add)
                    and isinstance(node.left, ast.Name)
                    and node.left.id == "TYPE_BASE"
                    and isinstance(node.right, ast.Constant)
                ):
                    kinds.add(node.right.value)
                if isinstance(node, ast.Call) and node.args:
                    fn = node.func
                    name = getattr(fn, "id", None) or getattr(fn, "attr", None)
                    first = node.args[0]
                    if (
                        name in {"problem", "problem_document", "_refuse"}
                        and isinstance(first, ast.Constant)
                        and isinstance(first.value, str)
                    ):
                        kinds.add(first.value)
    return kinds


def test_every_problem_kind_is_documented() -> None:
    raised = _raised_kinds()
    assert {"invalid-input", "infeasible", "timeout", "no-robot", "unreachable"} <= raised
    rows = _rows(_section("Problem kinds"))
    documented = {_ticked(r[0])[0].removesuffix("-<status>") for r in rows}
    assert raised - documented == set(), "raised in the code, missing from docs/api.md"
    assert documented - raised == set(), "in docs/api.md, raised nowhere"
    for r in rows:
        assert re.fullmatch(r"(\d{3}( or \d{3})?|any)", r[1]), r


def _exit_codes() -> set[tuple[str, int]]:
    """(name, value) of every `EXIT_* = <int>` of the schemas' errors and the CLI modules."""
    files = [ROOT / "schemas/src/springline/schemas/errors.py"]
    files += sorted((ROOT / "src/springline/cli").glob("*.py"))
    out = set()
    for path in files:
        for node in ast.parse(path.read_text()).body:
            if (
                isinstance(node, ast.Assign)
                and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name)
                and node.targets[0].id.startswith("EXIT_")
                and isinstance(node.value, ast.Constant)
            ):
                out.add((node.targets[0].id, node.value.value))
    return out


def test_every_exit_code_is_documented() -> None:
    codes = _exit_codes()
    from springline.schemas import errors

    named = {
        (n, v) for n, v in vars(errors).items() if n.startswith("EXIT_") and isinstance(v, int)
    }
    assert named <= codes
    rows = _rows(_section("Exit codes"))
    documented = {(_ticked(r[1])[0], int(r[0])) for r in rows if _ticked(r[1])}
    assert codes - documented == set(), "in the code, missing from docs/api.md"
    assert documented - codes == set(), "in docs/api.md, defined nowhere"


def test_exit_code_rule_is_the_documented_one() -> None:
    """The table's meanings are what `exit_code` does with a problem document."""
    from springline.schemas.errors import exit_code, problem_document

    assert exit_code(problem_document("infeasible", "x")) == 3
    assert exit_code(problem_document("timeout", "x", status=503)) == 4
    assert exit_code(problem_document("invalid-input", "x")) == 2
    assert exit_code(problem_document("payload-too-large", "x", status=413)) == 2
    assert exit_code(problem_document("internal", "x", status=500)) == 1


def test_readme_points_at_this_page() -> None:
    readme = (ROOT / "README.md").read_text()
    assert "docs/api.md" in readme
    assert "API.md's wire contract" not in readme
