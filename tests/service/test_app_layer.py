"""The application layer in-process: one validation, one serialisation, one error mapping."""

from __future__ import annotations

import json

import pytest
from service_support import sample_problem

from springline.engine import (
    IllConditionedError,
    InfeasibleError,
    InvalidProblemError,
    SolverFailedError,
    SolverTimeoutError,
)
from springline.schemas import Reproduction
from springline.schemas.errors import (
    EXIT_ILL_CONDITIONED,
    ILL_CONDITIONED,
    INFEASIBLE,
    INVALID,
    TIMEOUT,
)
from springline.service.app import OperationError, answer, exit_code, problem_for, run_operation
from springline.service.settings import Settings

LIMITS = Settings(max_nodes=50, max_samples=10, max_levels=3).limits()


def test_run_operation_returns_reproduction_bytes() -> None:
    body = run_operation("reproduce", sample_problem(30))
    result = Reproduction.model_validate_json(body)
    assert len(result.reproduction) == 30
    assert all(len(row) == 3 for row in result.reproduction)


def test_payload_forms_agree() -> None:
    p = sample_problem(12)
    as_dict = json.loads(run_operation("reproduce", p))
    as_bytes = json.loads(run_operation("reproduce", json.dumps(p).encode()))
    for doc in (as_dict, as_bytes):
        doc.pop("solver")
    assert as_dict == as_bytes


@pytest.mark.parametrize(
    ("mutate", "loc"),
    [
        (lambda p: p["constraints"][1].update(node=500), ["constraints", 1, "node"]),
        (lambda p: p["constraints"][0].update(radius=-1.0), ["constraints", 0, "radius"]),
        (lambda p: p["demonstrations"][0]["points"][3].pop(), ["demonstrations", 0, "points", 3]),
    ],
)
def test_invalid_input_is_located(mutate, loc) -> None:
    p = sample_problem(20)
    mutate(p)
    outcome = answer("reproduce", p)
    assert outcome.status == 422
    doc = json.loads(outcome.body)
    assert doc["type"] == INVALID
    assert any(e["loc"][: len(loc)] == loc for e in doc["errors"]), doc


def test_invalid_json_is_a_problem() -> None:
    outcome = answer("reproduce", b"{not json")
    assert outcome.status == 422
    assert json.loads(outcome.body)["type"] == INVALID


def test_limits_name_the_field() -> None:
    outcome = answer("reproduce", sample_problem(60), limits=LIMITS)
    doc = json.loads(outcome.body)
    assert outcome.status == 422
    assert doc["errors"][0]["loc"] == ["nodes"]
    request = {"problem": sample_problem(20), "constraint": "via", "samples": 11}
    doc = json.loads(answer("sensitivity", request, limits=LIMITS).body)
    assert ["samples"] in [e["loc"] for e in doc["errors"]]
    request = {"problem": sample_problem(60), "levels": [0, 0.5, 0.7, 1]}
    locs = [e["loc"] for e in json.loads(answer("family", request, limits=LIMITS).body)["errors"]]
    assert ["levels"] in locs
    assert ["problem", "nodes"] in locs


def test_unknown_sensitivity_constraint() -> None:
    doc = json.loads(answer("sensitivity", {"problem": sample_problem(20), "constraint": "x"}).body)
    assert doc["status"] == 422
    assert doc["errors"][0]["loc"] == ["constraint"]


def test_error_mapping_in_one_place() -> None:
    doc = problem_for(InvalidProblemError([(("constraints", 2, "node"), "bad")]))
    assert (doc.status, doc.type, doc.errors[0].loc) == (422, INVALID, ["constraints", 2, "node"])
    doc = problem_for(InfeasibleError("no way", ["start", "via"]))
    assert (doc.status, doc.type, doc.constraints) == (422, INFEASIBLE, ["start", "via"])
    assert problem_for(SolverTimeoutError("late")).status == 503
    assert problem_for(SolverTimeoutError("late")).type == TIMEOUT
    assert problem_for(SolverFailedError("kkt")).status == 500
    doc = problem_for(RuntimeError("secret detail"))
    assert doc.status == 500 and "secret" not in doc.detail
    assert exit_code(problem_for(InfeasibleError("x"))) == 3
    assert exit_code(problem_for(InvalidProblemError([((), "x")]))) == 2
    doc = problem_for(IllConditionedError("too far apart", [(("stretch",), "1e6 is ...")]))
    assert (doc.status, doc.type, doc.errors[0].loc) == (422, ILL_CONDITIONED, ["stretch"])
    assert exit_code(doc) == EXIT_ILL_CONDITIONED == 5


def test_an_ill_conditioned_refusal_names_the_field_on_every_operation(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A solve that cannot be certified is a 422 naming its cause, under `problem` in the
    requests that hold one (never the 500 of a solver failure)."""
    from springline.engine.qp import QP

    def fails(*args: object, **kwargs: object) -> None:
        raise SolverFailedError("no solver met the KKT check (clarabel: 1.0e+00)")

    monkeypatch.setattr(QP, "solve", fails)
    p = {**sample_problem(20), "stretch": 1e6}
    for name, body, loc in (
        ("reproduce", p, ["stretch"]),
        ("sensitivity", {"problem": p, "constraint": "via"}, ["problem", "stretch"]),
        ("family", {"problem": p}, ["problem", "stretch"]),
    ):
        outcome = answer(name, body)
        doc = json.loads(outcome.body)
        assert (outcome.status, doc["type"]) == (422, ILL_CONDITIONED), doc
        assert doc["errors"][0]["loc"] == loc


def test_operation_error_carries_its_document() -> None:
    with pytest.raises(OperationError) as info:
        run_operation("reproduce", sample_problem(60), limits=LIMITS)
    assert info.value.status == 422
    assert info.value.problem.errors[0].loc == ["nodes"]


def test_infeasible_problem() -> None:
    p = sample_problem(20)
    p["constraints"].append({"id": "clash", "node": 0, "center": [5.0, 5.0, 5.0]})
    outcome = answer("reproduce", p)
    doc = json.loads(outcome.body)
    assert outcome.status == 422
    assert doc["type"].endswith("infeasible")


def test_engine_locations_inside_a_request_are_prefixed(monkeypatch: pytest.MonkeyPatch) -> None:
    from springline import engine

    def refuse(request, **_):
        raise InvalidProblemError([(("constraints", 1, "node"), "cannot be used")])

    monkeypatch.setattr(engine, "sensitivity", refuse)
    request = {"problem": sample_problem(20), "constraint": "via", "samples": 3}
    doc = json.loads(answer("sensitivity", request).body)
    assert doc["status"] == 422
    assert doc["errors"][0]["loc"] == ["problem", "constraints", 1, "node"]
