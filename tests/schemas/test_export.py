"""The JSON Schema exported into schemas/json/ is current (fails when the models drift)."""

from __future__ import annotations

import json
from pathlib import Path

from springline.schemas import models_for_export
from springline.schemas.export import export, stale

JSON_DIR = Path(__file__).resolve().parents[2] / "schemas" / "json"


def test_exported_schema_is_current() -> None:
    bad = stale(JSON_DIR)
    assert bad == [], f"stale JSON Schema: {bad}; run: uv run python -m springline.schemas.export"


def test_every_model_is_exported_and_parses() -> None:
    names = {m.__name__ for m in models_for_export()}
    for required in ("Problem", "Reproduction", "SensitivityRequest", "SensitivityResult",
                     "FamilyRequest", "FamilyResult", "ProblemDocument"):  # fmt: skip
        assert required in names
    files = {p.stem for p in JSON_DIR.glob("*.json")}
    assert names <= files
    for path in JSON_DIR.glob("*.json"):
        schema = json.loads(path.read_text())
        assert schema.get("type") == "object" or "properties" in schema or "$defs" in schema


def test_stale_detects_drift(tmp_path: Path) -> None:
    """The check itself can fail: a changed, a missing and a superfluous file are named."""
    for path, text in export(tmp_path).items():
        path.write_text(text)
    assert stale(tmp_path) == []
    (tmp_path / "Problem.json").write_text("{}\n")
    (tmp_path / "Energies.json").unlink()
    (tmp_path / "Old.json").write_text("{}\n")
    assert stale(tmp_path) == ["Energies.json", "Old.json", "Problem.json"]


def test_every_file_names_its_dialect_and_id() -> None:
    """`$schema` says which JSON Schema the file is (2020-12, what pydantic generates) and
    `$id` names it by a stable URI ending in its file name; a validator of that dialect
    accepts each file, and the Problem schema accepts a real problem."""
    import jsonschema_rs

    from springline.engine.examples import via_point_problem
    from springline.schemas.export import DIALECT, ID_BASE

    ids = set()
    for path in sorted(JSON_DIR.glob("*.json")):
        schema = json.loads(path.read_text())
        assert schema["$schema"] == DIALECT, path.name
        assert schema["$id"] == f"{ID_BASE}{path.name}"
        ids.add(schema["$id"])
        validator = jsonschema_rs.validator_for(schema)
        assert isinstance(validator, jsonschema_rs.Draft202012Validator), path.name
    assert len(ids) == len(list(JSON_DIR.glob("*.json")))
    problem = jsonschema_rs.validator_for(json.loads((JSON_DIR / "Problem.json").read_text()))
    assert problem.is_valid(json.loads(via_point_problem().model_dump_json()))
    assert not problem.is_valid({"demonstrations": "none"})
