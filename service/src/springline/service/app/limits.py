"""Size limits on requests, checked after validation and reported with the offending location."""

from __future__ import annotations

from pydantic import BaseModel

from springline.schemas import FamilyRequest, Problem, SensitivityRequest
from springline.schemas.service import Limits

from .problems import INVALID, OperationError

Errors = list[tuple[tuple[str | int, ...], str]]


def problem_errors(problem: Problem, limits: Limits, prefix: tuple[str | int, ...] = ()) -> Errors:
    """Every limit a Problem breaks, each with its JSON location."""
    errors: Errors = []
    demos = problem.demonstrations
    if len(demos) > limits.max_demonstrations:
        errors.append(
            (
                (*prefix, "demonstrations"),
                f"{len(demos)} demonstrations exceed the limit of {limits.max_demonstrations}",
            )
        )
    if problem.dim > limits.max_dimensions:
        errors.append(
            (
                (*prefix, "demonstrations", 0, "points", 0),
                f"{problem.dim} dimensions exceed the limit of {limits.max_dimensions}",
            )
        )
    points = sum(len(d.points) for d in demos)
    if points > limits.max_points:
        errors.append(
            (
                (*prefix, "demonstrations"),
                f"{points} demonstration points exceed the limit of {limits.max_points}",
            )
        )
    if problem.n_nodes > limits.max_nodes:
        loc = ("nodes",) if problem.nodes is not None else ("demonstrations", 0, "points")
        errors.append(
            ((*prefix, *loc), f"{problem.n_nodes} nodes exceed the limit of {limits.max_nodes}")
        )
    for key, count, most in (
        ("constraints", len(problem.constraints), limits.max_constraints),
        ("obstacles", len(problem.obstacles), limits.max_obstacles),
    ):
        if count > most:
            errors.append(((*prefix, key), f"{count} {key} exceed the limit of {most}"))
    return errors


def check_limits(request: BaseModel, limits: Limits) -> None:
    """Raise a located 422 when `request` (a Problem or an analysis request) is too large."""
    errors: Errors = []
    if isinstance(request, Problem):
        errors = problem_errors(request, limits)
    elif isinstance(request, SensitivityRequest):
        errors = problem_errors(request.problem, limits, ("problem",))
        if request.samples > limits.max_samples:
            errors.append(
                (
                    ("samples",),
                    f"{request.samples} samples exceed the limit of {limits.max_samples}",
                )
            )
    elif isinstance(request, FamilyRequest):
        errors = problem_errors(request.problem, limits, ("problem",))
        if len(request.levels) > limits.max_levels:
            errors.append(
                (
                    ("levels",),
                    f"{len(request.levels)} levels exceed the limit of {limits.max_levels}",
                )
            )
    if errors:
        first_loc, first_msg = errors[0]
        raise OperationError.make(
            422,
            INVALID,
            "Request too large",
            f"{'.'.join(map(str, first_loc))}: {first_msg}",
            errors,
        )
