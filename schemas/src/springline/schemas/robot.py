"""Robot messages: execute requests, plans, joint commands and states, status (API.md).

Shaped so that a ROS user maps them one to one: `JointState` is `sensor_msgs/JointState`,
`JointCommand` is a `trajectory_msgs/JointTrajectoryPoint` with its joint names, `Plan` is a
`trajectory_msgs/JointTrajectory`. Joint names come from the robot's URDF; units are SI
(metres, radians, seconds); `stamp` is seconds since the Unix epoch and `seq` counts up per
publisher, on every message.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from ._base import SAFE_ID, FiniteFloat, LocatedErrors, Model, OpenModel, matrix_errors

Vector = list[FiniteFloat]


class Stamped(Model):
    """Common header: wall-clock stamp (s since the Unix epoch) and per-publisher counter."""

    stamp: FiniteFloat = Field(default=0.0, ge=0, description="Seconds since the Unix epoch.")
    seq: int = Field(default=0, ge=0, description="Counts up per publisher.")


class QuaternionPath(Model):
    """One tool orientation per node, as unit quaternions (x, y, z, w), ROS ordering."""

    quaternions: list[Vector] = Field(description="n x 4 quaternions (x, y, z, w).")

    @model_validator(mode="after")
    def _check(self) -> QuaternionPath:
        errors = LocatedErrors("QuaternionPath")
        for i, q in enumerate(self.quaternions):
            if len(q) != 4:
                errors.add(("quaternions", i), f"a quaternion has 4 values, got {len(q)}")
            elif math.sqrt(sum(v * v for v in q)) < 1e-6:
                errors.add(("quaternions", i), "a quaternion must not be zero")
        if not self.quaternions:
            errors.add(("quaternions",), "needs at least one quaternion")
        errors.raise_if_any()
        return self


class StoredReproductionRef(Model):
    """A reproduction stored with a skill in the service's skill store."""

    skill: str = Field(
        min_length=1, max_length=40, pattern=SAFE_ID, description="Skill id (a key chunk)."
    )
    reproduction_id: str = Field(
        min_length=1, max_length=40, pattern=SAFE_ID, description="Stored reproduction id."
    )


class ExecuteRequest(Model):
    """Query to the bridge: execute (or plan) a Cartesian tool path on one robot."""

    reproduction: list[Vector] | StoredReproductionRef = Field(
        description="Tool path, n x 3 (metres, robot base frame), or a stored reproduction."
    )
    orientation: Literal["hold", "free"] | QuaternionPath = Field(
        default="hold",
        description="`hold` keeps the tool orientation of the start, `free` is position only, "
        "or one quaternion per node.",
    )
    speed_scale: FiniteFloat = Field(
        default=0.5, gt=0, le=1, description="Fraction of the velocity, acceleration, jerk limits."
    )
    rate_hz: FiniteFloat = Field(default=100.0, ge=10, le=1000, description="Stream rate (Hz).")
    dry_run: bool = Field(default=False, description="Plan and reply; move nothing.")
    initial_position: Vector | None = Field(
        default=None,
        description="Joint configuration to plan from when planning without a robot "
        "(radians); ignored when a robot reports its state.",
    )
    path_tolerance: FiniteFloat = Field(
        default=0.001,
        gt=0,
        le=0.05,
        description="Largest distance (m) the tool may be from the reproduction's polyline at "
        "any instant of the motion (checked at 1 kHz by forward kinematics before it starts).",
    )
    orientation_tolerance: FiniteFloat = Field(
        default=0.5 * math.pi / 180.0,
        gt=0,
        le=0.5,
        description="Largest angle (rad) between the tool's and the requested orientation "
        "(`hold` or quaternions) at any instant.",
    )
    max_approach: FiniteFloat = Field(
        default=0.25,
        ge=0,
        le=2.0,
        description="Largest distance (m) from the tool to node 0 that is approached along a "
        "straight line before the path; farther is refused (`not-at-start`).",
    )
    sample_hz: FiniteFloat | None = Field(
        default=None,
        ge=1,
        le=1000,
        description="When set, the Plan carries the trajectory sampled at this rate "
        "(`samples`): exactly what will be streamed.",
    )

    @model_validator(mode="after")
    def _check(self) -> ExecuteRequest:
        errors = LocatedErrors("ExecuteRequest")
        if isinstance(self.reproduction, list):
            width = matrix_errors(errors, ("reproduction",), self.reproduction, min_rows=1)
            if width is not None and width != 3:
                errors.add(("reproduction",), f"a tool path has 3 columns (x, y, z), got {width}")
            n = len(self.reproduction)
            if (
                isinstance(self.orientation, QuaternionPath)
                and len(self.orientation.quaternions) != n
            ):
                errors.add(
                    ("orientation", "quaternions"),
                    f"needs one quaternion per node: {len(self.orientation.quaternions)} "
                    f"quaternions, {n} nodes",
                )
        errors.raise_if_any()
        return self


class Approach(OpenModel):
    """The straight Cartesian line from the tool's pose to node 0, run before the path."""

    distance: float = Field(description="Tool distance from its start pose to node 0 (m).")
    duration: float = Field(description="Time the approach takes, ending at rest (s).")
    start: list[float] = Field(description="Tool position it starts from (m).")


class TrajectorySamples(OpenModel):
    """The planned trajectory sampled at `rate_hz` (from t = 0 to the end, the end included)."""

    rate_hz: float
    t: list[float] = Field(description="Sample times (s).")
    positions: list[list[float]] = Field(description="m x n_joints (rad).")
    velocities: list[list[float]] = Field(description="m x n_joints (rad/s).")
    accelerations: list[list[float]] = Field(description="m x n_joints (rad/s^2).")
    tool_positions: list[list[float]] = Field(description="m x 3, forward kinematics (m).")


class Plan(OpenModel):
    """The reply to `execute` and `plan`: the joint trajectory the bridge will stream.

    `joint_path` holds one configuration per node (JointTrajectory.points[i].positions) and
    `times` the time from start at which the trajectory passes it (closest approach: the
    motion may round a corner within `path_tolerance` rather than stop on it).
    """

    stamp: float = 0.0
    seq: int = 0
    execution: str
    robot: str = ""
    duration: float = Field(description="Duration of the trajectory (s), start and end at rest.")
    joint_names: list[str]
    joint_path: list[list[float]] = Field(description="n x n_joints configurations (rad).")
    times: list[float] = Field(default_factory=list, description="Time of each node (s).")
    start_position: list[float] = Field(
        default_factory=list, description="The configuration the trajectory starts from (rad)."
    )
    max_ik_residual: float = Field(description="Largest tool position residual of the IK (m).")
    ik_residuals: list[float] = Field(
        default_factory=list,
        description="Per node: the tool's distance from the node where the motion passes it (m).",
    )
    ik_rotation_residuals: list[float] = Field(
        default_factory=list,
        description="Per node: the tool's angle from the requested orientation there (rad).",
    )
    path_tolerance: float = Field(default=0.001, description="The request's bound (m).")
    max_path_deviation: float = Field(
        default=0.0,
        description="Largest distance (m) of the tool from the reproduction's polyline (or the "
        "approach line) over the trajectory sampled at 1 kHz.",
    )
    max_orientation_deviation: float | None = Field(
        default=None,
        description="Largest angle (rad) from the requested orientation over the 1 kHz samples "
        "(None with `free`).",
    )
    approach: Approach | None = Field(
        default=None, description="The approach to node 0, when the tool was not there."
    )
    following_error: list[float] = Field(
        default_factory=list,
        description="Per-joint bound (rad) on |reference - measured| past which the execution "
        "stops and faults.",
    )
    peak_velocity_ratio: float = Field(default=0.0, description="max |v| / limit over joints.")
    speed_scale: float = 1.0
    rate_hz: float = 100.0
    dry_run: bool = False
    planning_ms: float = Field(default=0.0, description="IK plus time law wall time (ms).")
    samples: TrajectorySamples | None = Field(
        default=None, description="The trajectory sampled at the request's `sample_hz`."
    )


class JointCommand(Stamped):
    """Bridge -> driver, at the stream rate: the setpoint of one period (JointTrajectoryPoint).

    `velocity` is what a velocity-controlled arm executes (it includes the bridge's position
    feedback); `position` and `acceleration` are the reference at this instant.
    """

    execution: str = ""
    name: list[str]
    position: Vector
    velocity: Vector
    acceleration: Vector = Field(default_factory=list)

    @model_validator(mode="after")
    def _check(self) -> JointCommand:
        _same_length(self, "JointCommand", ("position", "velocity", "acceleration"))
        return self


class JointState(Stamped):
    """Driver or mock robot -> everyone, at a fixed rate (sensor_msgs/JointState)."""

    name: list[str]
    position: Vector
    velocity: Vector = Field(default_factory=list)
    effort: Vector = Field(default_factory=list)

    @model_validator(mode="after")
    def _check(self) -> JointState:
        _same_length(self, "JointState", ("position", "velocity", "effort"))
        return self


class Status(Stamped):
    """Bridge -> everyone: state of the current (or last) execution on one robot."""

    robot: str = ""
    execution: str = ""
    state: Literal["idle", "planned", "running", "done", "stopped", "fault"]
    progress: FiniteFloat = Field(default=0.0, ge=0, le=1, description="Fraction of duration.")
    tracking_error: FiniteFloat | None = Field(
        default=None, ge=0, description="Tool distance between reference and measured (m)."
    )
    message: str = ""
    estop: bool = Field(default=False, description="The emergency stop is latched.")
    period_p50: FiniteFloat | None = Field(default=None, description="Stream period median (s).")
    period_p99: FiniteFloat | None = Field(default=None, description="Stream period p99 (s).")
    period_max: FiniteFloat | None = Field(default=None, description="Longest period (s).")
    commands: int = Field(default=0, ge=0, description="Commands sent in this execution.")
    rejected_states: int = Field(
        default=0,
        ge=0,
        description="Joint states the bridge refused since it started (malformed, stamped "
        "in the future, or an impossible seq jump).",
    )


class Estop(Model):
    """Emergency stop: any payload latches it; `{"reset": true}` clears it."""

    reset: bool = False
    stamp: FiniteFloat = 0.0
    seq: int = 0
    source: str = ""


class CancelRequest(Model):
    """Query to the bridge: controlled stop of the running execution (of `execution`, if set)."""

    execution: str | None = None


class CommandRefusal(Stamped):
    """Driver or mock robot -> everyone: a joint command refused instead of executed."""

    robot: str = ""
    command_seq: int = Field(ge=0, description="`seq` of the refused command.")
    execution: str = ""
    reason: str


def _same_length(model: Model, title: str, fields: tuple[str, ...]) -> None:
    """Every non-empty vector field has one entry per joint name (first must be non-empty)."""
    errors = LocatedErrors(title)
    n = len(model.name)  # type: ignore[attr-defined]
    if n == 0:
        errors.add(("name",), "needs at least one joint name")
    for i, f in enumerate(fields):
        values = getattr(model, f)
        if (i == 0 or values) and len(values) != n:
            errors.add((f,), f"needs one value per joint: {len(values)} values, {n} names")
    errors.raise_if_any()


EXPORT = [
    "ExecuteRequest",
    "QuaternionPath",
    "StoredReproductionRef",
    "Plan",
    "Approach",
    "TrajectorySamples",
    "JointCommand",
    "JointState",
    "Status",
    "Estop",
    "CancelRequest",
    "CommandRefusal",
]
