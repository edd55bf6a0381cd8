"""Robot messages: the wire contract of API.md, validation with locations, ROS-shaped fields."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from springline.schemas.robot import (
    EXPORT,
    ExecuteRequest,
    JointCommand,
    JointState,
    Plan,
    Status,
    StoredReproductionRef,
)

NAMES = [f"j2s7s300_joint_{i}" for i in range(1, 8)]


def locs(exc: ValidationError) -> list[tuple]:
    return [tuple(e["loc"]) for e in exc.errors()]


def test_api_examples_parse() -> None:
    ExecuteRequest.model_validate_json(
        '{"reproduction": [[0.1, 0.2, 0.3]], "orientation": "hold", "speed_scale": 0.5,'
        ' "rate_hz": 100, "dry_run": false}'
    )
    req = ExecuteRequest.model_validate({"reproduction": {"skill": "s1", "reproduction_id": "r1"}})
    assert isinstance(req.reproduction, StoredReproductionRef)
    req = ExecuteRequest.model_validate(
        {
            "reproduction": [[0, 0, 1], [0, 0, 1.1]],
            "orientation": {"quaternions": [[0, 0, 0, 1]] * 2},
        }
    )
    JointState.model_validate(
        {
            "stamp": 1765620000.01,
            "seq": 17,
            "name": NAMES,
            "position": [3.0] * 7,
            "velocity": [0.0] * 7,
            "effort": [0.0] * 7,
        }
    )
    JointCommand.model_validate(
        {
            "stamp": 1.0,
            "seq": 1,
            "execution": "e-42",
            "name": NAMES,
            "position": [3.0] * 7,
            "velocity": [0.0] * 7,
            "acceleration": [0.0] * 7,
        }
    )
    Status.model_validate(
        {
            "stamp": 1.0,
            "execution": "e-42",
            "state": "running",
            "progress": 0.4,
            "tracking_error": 0.0008,
            "message": "",
        }
    )
    Plan.model_validate(
        {
            "execution": "e-42",
            "duration": 12.3,
            "joint_names": NAMES,
            "joint_path": [[3.0] * 7],
            "max_ik_residual": 0.0001,
        }
    )


def test_execute_request_refusals_name_their_location() -> None:
    with pytest.raises(ValidationError) as info:
        ExecuteRequest.model_validate({"reproduction": [[0, 0, 1], [0, 0]]})
    assert ("reproduction", 1) in locs(info.value)
    with pytest.raises(ValidationError) as info:
        ExecuteRequest.model_validate({"reproduction": [[0, 0], [0, 1]]})
    assert ("reproduction",) in locs(info.value)
    with pytest.raises(ValidationError) as info:
        ExecuteRequest.model_validate(
            {"reproduction": [[0, 0, 1]] * 3, "orientation": {"quaternions": [[0, 0, 0, 1]]}}
        )
    assert ("orientation", "quaternions") in locs(info.value)
    for bad in ({"speed_scale": 0}, {"speed_scale": 1.5}, {"rate_hz": 0}, {"extra": 1}):
        with pytest.raises(ValidationError):
            ExecuteRequest.model_validate({"reproduction": [[0, 0, 1]], **bad})
    with pytest.raises(ValidationError):
        ExecuteRequest.model_validate_json('{"reproduction": [[0, 0, NaN]]}')


def test_joint_vectors_need_one_value_per_name() -> None:
    with pytest.raises(ValidationError) as info:
        JointState(name=NAMES, position=[0.0] * 6)
    assert ("position",) in locs(info.value)
    with pytest.raises(ValidationError) as info:
        JointCommand(name=NAMES, position=[0.0] * 7, velocity=[0.0] * 5)
    assert ("velocity",) in locs(info.value)


def test_every_message_has_stamp_and_seq() -> None:
    for model in (JointState, JointCommand, Status, Plan):
        assert {"stamp", "seq"} <= set(model.model_fields)
    assert {"name", "position", "velocity", "effort"} <= set(JointState.model_fields)
    assert {"joint_names", "joint_path", "duration", "max_ik_residual"} <= set(Plan.model_fields)
    assert set(EXPORT) >= {"ExecuteRequest", "Plan", "JointCommand", "JointState", "Status"}


def test_round_trip_is_exact() -> None:
    s = Status(stamp=2.0, seq=3, execution="e-1", state="done", progress=1.0, tracking_error=1e-4)
    assert Status.model_validate_json(s.model_dump_json()) == s
    assert json.loads(s.model_dump_json())["state"] == "done"
