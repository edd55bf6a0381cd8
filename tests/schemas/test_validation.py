"""Every bad input of issue 2 item 3 is refused, and the error names its JSON location.

Non-finite numbers, ragged or empty arrays, mismatched dimensions, node out of range,
negative radius, u < -radius, duplicate or unknown ids, dims out of range, a demonstration
point inside an obstacle; plus the range checks of the requests. Each case starts from a
valid document, breaks one thing, and asserts the pydantic ValidationError `loc`.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from typing import Any

import pytest
from pydantic import BaseModel, ValidationError

from springline.schemas import (
    FamilyRequest,
    Problem,
    SensitivityRequest,
    validation_problem,
)


def base_problem() -> dict[str, Any]:
    return {
        "demonstrations": [
            {
                "points": [[0.0, 0.1, 0.2], [0.1, 0.1, 0.2], [0.2, 0.0, 0.2], [0.3, 0.0, 0.2]],
                "times": [0.0, 0.1, 0.2, 0.3],
                "weight": 1.0,
            },
            {"points": [[0.0, 0.1, 0.2], [0.15, 0.05, 0.2], [0.3, 0.0, 0.2]], "weight": 2.0},
        ],
        "nodes": 5,
        "constraints": [
            {"id": "start", "node": 0, "center": [0.0, 0.1, 0.2], "radius": 0.0},
            {"id": "via", "node": 2, "center": [0.2, 0.0, 0.2], "radius": 0.01, "dims": [1]},
            {"id": "goal", "node": -1, "center": [0.3, 0.0, 0.2], "radius": 0.0},
        ],
        "obstacles": [
            {"id": "box", "kind": "box", "min": [0.1, 0.3, 0.0], "max": [0.2, 0.4, 1.0]},
            {"id": "ball", "kind": "sphere", "center": [0.1, -0.3, 0.2], "radius": 0.05},
        ],
        "obstacle_dims": [0, 1],
        "obstacle_confidence": 0.5,
    }


def setter(path: tuple, value: Any) -> Callable[[dict], None]:
    def apply(doc: dict) -> None:
        target = doc
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return apply


def deleter(path: tuple) -> Callable[[dict], None]:
    def apply(doc: dict) -> None:
        target = doc
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]

    return apply


NAN, INF = math.nan, math.inf

PROBLEM_CASES: list[tuple[str, Callable[[dict], None], tuple]] = [
    # non-finite numbers, wherever they are
    ("nan in a point", setter(("demonstrations", 0, "points", 1, 2), NAN),
     ("demonstrations", 0, "points", 1, 2)),
    ("inf in a point", setter(("demonstrations", 1, "points", 0, 0), INF),
     ("demonstrations", 1, "points", 0, 0)),
    ("nan time", setter(("demonstrations", 0, "times", 2), NAN), ("demonstrations", 0, "times", 2)),
    ("inf weight", setter(("demonstrations", 0, "weight"), INF), ("demonstrations", 0, "weight")),
    ("nan centre", setter(("constraints", 1, "center", 0), NAN), ("constraints", 1, "center", 0)),
    ("inf radius", setter(("constraints", 1, "radius"), INF), ("constraints", 1, "radius")),
    ("nan perturbation", setter(("constraints", 1, "perturbation"), NAN),
     ("constraints", 1, "perturbation")),
    ("inf stretch", setter(("stretch",), INF), ("stretch",)),
    ("nan bend", setter(("bend",), NAN), ("bend",)),
    ("nan obstacle_confidence", setter(("obstacle_confidence",), NAN), ("obstacle_confidence",)),
    ("inf box max", setter(("obstacles", 0, "max", 1), -INF), ("obstacles", 0, "max", 1)),
    # ragged or empty arrays
    ("ragged points", setter(("demonstrations", 0, "points", 2), [0.2, 0.0]),
     ("demonstrations", 0, "points", 2)),
    ("empty row", setter(("demonstrations", 0, "points", 0), []),
     ("demonstrations", 0, "points", 0)),
    ("no points", setter(("demonstrations", 1, "points"), []), ("demonstrations", 1, "points")),
    ("one point", setter(("demonstrations", 1, "points"), [[0.0, 0.1, 0.2]]),
     ("demonstrations", 1, "points")),
    ("no demonstrations", setter(("demonstrations",), []), ("demonstrations",)),
    ("times length", setter(("demonstrations", 0, "times"), [0.0, 0.1]),
     ("demonstrations", 0, "times")),
    ("times not increasing", setter(("demonstrations", 0, "times"), [0.0, 0.2, 0.2, 0.3]),
     ("demonstrations", 0, "times", 2)),
    # mismatched dimensions
    ("demo of other d", setter(("demonstrations", 1, "points"), [[0.0, 0.1], [0.3, 0.0]]),
     ("demonstrations", 1, "points")),
    ("centre of other d", setter(("constraints", 2, "center"), [0.3, 0.0]),
     ("constraints", 2, "center")),
    ("box min of other d", setter(("obstacles", 0, "min"), [0.1, 0.3]), ("obstacles", 0, "min")),
    ("sphere centre of other d", setter(("obstacles", 1, "center"), [0.1, -0.3, 0.2, 0.0]),
     ("obstacles", 1, "center")),
    # node out of range
    ("node = N", setter(("constraints", 1, "node"), 5), ("constraints", 1, "node")),
    ("node = -N - 1", setter(("constraints", 2, "node"), -6), ("constraints", 2, "node")),
    ("nodes < 3", setter(("nodes",), 2), ("nodes",)),
    # radius and perturbation
    ("negative radius", setter(("constraints", 1, "radius"), -0.01), ("constraints", 1, "radius")),
    ("u below -radius", setter(("constraints", 1, "perturbation"), -0.02),
     ("constraints", 1, "perturbation")),
    ("u below -0 (pinned)", setter(("constraints", 0, "perturbation"), -1e-9),
     ("constraints", 0, "perturbation")),
    # ids
    ("duplicate constraint id", setter(("constraints", 2, "id"), "start"),
     ("constraints", 2, "id")),
    ("reserved constraint id", setter(("constraints", 1, "id"), "obstacle:box:3"),
     ("constraints", 1, "id")),
    ("duplicate obstacle id", setter(("obstacles", 1, "id"), "box"), ("obstacles", 1, "id")),
    # dims
    ("dims out of range", setter(("constraints", 1, "dims"), [0, 3]),
     ("constraints", 1, "dims", 1)),
    ("negative dim", setter(("constraints", 1, "dims"), [-1]), ("constraints", 1, "dims", 0)),
    ("empty dims", setter(("constraints", 1, "dims"), []), ("constraints", 1, "dims")),
    ("duplicate dims", setter(("constraints", 1, "dims"), [1, 1]), ("constraints", 1, "dims")),
    ("obstacle_dims out of range", setter(("obstacle_dims",), [0, 5]), ("obstacle_dims", 1)),
    # geometry
    ("box max below min", setter(("obstacles", 0, "max", 0), 0.05), ("obstacles", 0, "max", 0)),
    ("demo inside the box", setter(("demonstrations", 0, "points", 2), [0.15, 0.35, 0.5]),
     ("demonstrations", 0, "points", 2)),
    ("demo inside the sphere", setter(("demonstrations", 1, "points", 1), [0.1, -0.29, 0.9]),
     ("demonstrations", 1, "points", 1)),
    ("demo through the box between samples",
     setter(("demonstrations", 0, "points", 2), [0.25, 0.5, 0.2]),
     ("demonstrations", 0, "points", 2)),
    # ranges and unknown fields
    ("obstacle_confidence > 1", setter(("obstacle_confidence",), 1.5), ("obstacle_confidence",)),
    ("zero weight", setter(("demonstrations", 0, "weight"), 0.0), ("demonstrations", 0, "weight")),
    ("negative stretch", setter(("stretch",), -1.0), ("stretch",)),
    ("unknown norm", setter(("constraints", 1, "norm"), "l2"), ("constraints", 1, "norm")),
    ("unknown field", setter(("bogus",), 1), ("bogus",)),
    ("missing node", deleter(("constraints", 1, "node")), ("constraints", 1, "node")),
]  # fmt: skip


def locs(exc: ValidationError) -> list[tuple]:
    """Error locations as JSON paths (pydantic's union tag after an obstacle index dropped)."""
    out = []
    for e in exc.errors():
        loc = list(e["loc"])
        for i in range(len(loc) - 2):
            if loc[i] == "obstacles" and isinstance(loc[i + 1], int) and loc[i + 2] in TAGS:
                del loc[i + 2]
                break
        out.append(tuple(loc))
    return out


TAGS = ("box", "sphere")


def raw_locs(exc: ValidationError) -> list[tuple]:
    return [tuple(e["loc"]) for e in exc.errors()]


def test_base_documents_are_valid() -> None:
    problem = Problem.model_validate(base_problem())
    assert problem.n_nodes == 5 and problem.dim == 3
    SensitivityRequest.model_validate({"problem": base_problem(), "constraint": "via"})
    FamilyRequest.model_validate({"problem": base_problem(), "levels": [0.0, 1.0]})


@pytest.mark.parametrize(
    ("mutate", "loc"), [c[1:] for c in PROBLEM_CASES], ids=[c[0] for c in PROBLEM_CASES]
)
def test_bad_problem_refused_with_location(mutate, loc) -> None:
    doc = copy.deepcopy(base_problem())
    mutate(doc)
    with pytest.raises(ValidationError) as info:
        Problem.model_validate(doc)
    assert loc in locs(info.value), locs(info.value)
    # Nested in a request, the location is prefixed with "problem".
    with pytest.raises(ValidationError) as info:
        FamilyRequest.model_validate({"problem": doc})
    assert ("problem", *loc) in locs(info.value), locs(info.value)


def test_non_finite_numbers_refused_from_json_text() -> None:
    """JSON text with NaN / Infinity literals (Python's json writes them) is refused too."""
    doc = base_problem()
    doc["demonstrations"][0]["points"][1][0] = NAN
    doc["constraints"][2]["center"][1] = INF
    text = json.dumps(doc)
    assert "NaN" in text and "Infinity" in text
    with pytest.raises(ValidationError) as info:
        Problem.model_validate_json(text)
    found = locs(info.value)
    assert ("demonstrations", 0, "points", 1, 0) in found
    assert ("constraints", 2, "center", 1) in found


def test_obstacle_field_location_is_a_json_path() -> None:
    """pydantic puts the union member (`sphere`) in its own location; the problem document
    that goes on the wire names the JSON path of the input (API.md)."""
    from springline.schemas import validation_problem

    doc = base_problem()
    doc["obstacles"][1]["radius"] = -0.05
    with pytest.raises(ValidationError) as info:
        Problem.model_validate(doc)
    wire = [tuple(e.loc) for e in validation_problem(info.value).errors]
    assert ("obstacles", 1, "radius") in wire, wire


def test_negative_sphere_radius_refused() -> None:
    doc = base_problem()
    doc["obstacles"][1]["radius"] = -0.05
    with pytest.raises(ValidationError) as info:
        Problem.model_validate(doc)
    assert ("obstacles", 1, "radius") in locs(info.value), locs(info.value)


def test_every_error_reported_at_once() -> None:
    doc = base_problem()
    doc["constraints"][0]["node"] = 99
    doc["constraints"][1]["dims"] = [7]
    doc["constraints"][2]["center"] = [1.0]
    with pytest.raises(ValidationError) as info:
        Problem.model_validate(doc)
    found = locs(info.value)
    for loc in (("constraints", 0, "node"), ("constraints", 1, "dims", 0)):
        assert loc in found, found
    assert ("constraints", 2, "center") in found, found


SENSITIVITY_CASES: list[tuple[str, dict, tuple]] = [
    ("unknown constraint id", {"constraint": "nope"}, ("constraint",)),
    ("obstacle id is not a point constraint", {"constraint": "obstacle:box:0"}, ("constraint",)),
    ("u_min below -radius", {"constraint": "via", "u_min": -0.02}, ("u_min",)),
    ("u_max not above u_min", {"constraint": "via", "u_min": 0.1, "u_max": 0.1}, ("u_max",)),
    ("u_max nan", {"constraint": "via", "u_max": NAN}, ("u_max",)),
    ("u_min inf", {"constraint": "via", "u_min": INF}, ("u_min",)),
    ("too few samples", {"constraint": "via", "samples": 1}, ("samples",)),
    ("too many samples", {"constraint": "via", "samples": 1001}, ("samples",)),
]


@pytest.mark.parametrize(
    ("fields", "loc"), [c[1:] for c in SENSITIVITY_CASES], ids=[c[0] for c in SENSITIVITY_CASES]
)
def test_bad_sensitivity_request_refused(fields: dict, loc: tuple) -> None:
    with pytest.raises(ValidationError) as info:
        SensitivityRequest.model_validate({"problem": base_problem(), **fields})
    found = locs(info.value)
    assert any(f[: len(loc)] == loc for f in found), found


@pytest.mark.parametrize(
    ("levels", "loc"),
    [
        ([0.0, 1.5], ("levels", 1)),
        ([-0.1], ("levels", 0)),
        ([NAN], ("levels", 0)),
        ([], ("levels",)),
    ],
)
def test_bad_family_levels_refused(levels: list, loc: tuple) -> None:
    with pytest.raises(ValidationError) as info:
        FamilyRequest.model_validate({"problem": base_problem(), "levels": levels})
    assert loc in locs(info.value), locs(info.value)


def test_problem_document_names_the_location() -> None:
    doc = base_problem()
    doc["constraints"][1]["node"] = 12
    with pytest.raises(ValidationError) as info:
        SensitivityRequest.model_validate({"problem": doc, "constraint": "via"})
    pd = validation_problem(info.value)
    assert pd.status == 422 and pd.type.endswith("invalid-input")
    assert ["problem", "constraints", 1, "node"] in [e.loc for e in pd.errors]
    assert "problem.constraints.1.node" in pd.detail


def test_models_are_immutable() -> None:
    problem = Problem.model_validate(base_problem())
    with pytest.raises(ValidationError):
        problem.nodes = 7  # type: ignore[misc]
    assert isinstance(problem, BaseModel)


BOUNDED = [
    (("demonstrations", 0, "points", 1, 0), 1e6, 1.0000000001e6),
    (("demonstrations", 0, "points", 1, 2), -1e6, -1.0000000001e6),
    (("demonstrations", 1, "weight"), 1e6, 1.0000001e6),
    (("demonstrations", 1, "weight"), 1e-6, 9.99e-7),
    (("demonstrations", 0, "times", 3), 1e12, 1.0000001e12),
    (("constraints", 1, "center", 0), -1e6, -1e7),
    (("constraints", 1, "radius"), 1e6, 1e155),
    (("constraints", 1, "perturbation"), 1e6, 1e308),
    (("obstacles", 0, "max", 2), 1e6, 1e50),
    (("obstacles", 0, "min", 2), -1e6, -1e50),
    (("obstacles", 1, "center", 2), 1e6, 1e160),
    (("obstacles", 1, "radius"), 1e-300, 1e155),
    (("stretch",), 1e6, 1e20),
    (("bend",), 0.0, 1e300),
]


@pytest.mark.parametrize(("path", "edge", "past"), BOUNDED)
def test_magnitudes_are_bounded_at_a_documented_edge(path: tuple, edge: float, past: float) -> None:
    """Coordinates, radii, perturbations 1e6; weights 1e-6..1e6; stretch, bend 0..1e6; times
    1e12: the edge is accepted, past it is refused at its location, and the JSON Schema
    says the same (`minimum`, `maximum`)."""
    ok = base_problem()
    setter(path, edge)(ok)
    Problem.model_validate(ok)
    bad = base_problem()
    setter(path, past)(bad)
    with pytest.raises(ValidationError) as info:
        Problem.model_validate(bad)
    assert path in locs(info.value)


def test_the_bounds_are_in_the_json_schema_and_the_descriptions() -> None:
    schema = json.dumps(Problem.model_json_schema())
    for text in ('"maximum": 1000000.0', '"minimum": -1000000.0', '"minimum": 1e-06'):
        assert text in schema
    fields = Problem.model_fields
    assert "1e6" in (fields["stretch"].description or "")
    assert "1e6" in (fields["bend"].description or "")


@pytest.mark.parametrize(
    ("fields", "loc"), [({"u_min": -1e7}, ("u_min",)), ({"u_max": 1e308}, ("u_max",))]
)
def test_sensitivity_range_is_bounded(fields: dict, loc: tuple) -> None:
    with pytest.raises(ValidationError) as info:
        SensitivityRequest.model_validate(
            {"problem": base_problem(), "constraint": "via", **fields}
        )
    assert loc in [found[: len(loc)] for found in locs(info.value)]


def test_skill_defaults_are_bounded() -> None:
    from springline.schemas.service import ProblemParameters

    with pytest.raises(ValidationError) as info:
        ProblemParameters.model_validate({"stretch": 1e20, "bend": -1.0})
    assert {("stretch",), ("bend",)} <= set(locs(info.value))
