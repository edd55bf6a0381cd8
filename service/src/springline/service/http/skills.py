"""REST routes for the skill store (`/v1/skills`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated

import anyio.to_thread
from fastapi import Header, Path, Query, Request
from fastapi.responses import Response

from springline.schemas.service import ReproductionPage, Skill, SkillPage, StoredReproduction

from ..app.problems import Outcome
from ..app.skills import MAX_OFFSET, SkillService
from ..pool import Abandonable
from . import examples
from .disconnect import unless_abandoned
from .errors import outcome_response
from .routes import body_spec, ok, problem_responses, v1

SkillId = Annotated[str, Path(min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_-]+$")]
IdempotencyKey = Annotated[
    str | None,
    Header(
        alias="Idempotency-Key",
        min_length=1,
        max_length=200,
        description="A retried request with the same key stores once and returns the first result.",
    ),
]
Offset = Annotated[int, Query(ge=0, le=MAX_OFFSET)]
Limit = Annotated[int, Query(ge=1, le=500)]


def _skills(request: Request) -> SkillService:
    return request.app.state.runtime.skills


async def _chunks(request: Request) -> list[bytes]:
    """The request's body as the chunks it arrived in (Starlette's `stream()`): the solver
    worker joins them, so the event loop never copies a large document whole."""
    return [chunk async for chunk in request.stream() if chunk]


async def _run(call: Callable[[], Outcome], created: bool = False) -> Response:
    outcome = await anyio.to_thread.run_sync(call)
    return outcome_response(outcome, 201 if created and outcome.ok else None)


@v1.post(
    "/skills",
    operation_id="createSkill",
    tags=["skills"],
    status_code=201,
    summary="Create a skill",
    response_model=Skill,
    responses={**ok(examples.SKILL_RESULT, 201), **problem_responses(401, 409, 413, 422)},
    openapi_extra=body_spec("SkillCreate", examples.SKILL),
)
async def create_skill(request: Request, idempotency_key: IdempotencyKey = None) -> Response:
    """POST /v1/skills: a named set of demonstrations with default parameters."""
    body = await _chunks(request)
    return await _run(lambda: _skills(request).create(body, idempotency_key), created=True)


@v1.get(
    "/skills",
    operation_id="listSkills",
    tags=["skills"],
    summary="List skills (newest first, paginated)",
    response_model=SkillPage,
    responses={**ok(examples.SKILL_PAGE), **problem_responses(401, 422)},
)
async def list_skills(request: Request, offset: Offset = 0, limit: Limit = 50) -> Response:
    """GET /v1/skills?offset=&limit=."""
    return await _run(lambda: _skills(request).list(offset, limit))


@v1.get(
    "/skills/{skill_id}",
    operation_id="getSkill",
    tags=["skills"],
    summary="Get a skill",
    response_model=Skill,
    responses={**ok(examples.SKILL_RESULT), **problem_responses(401, 404, 422)},
)
async def get_skill(request: Request, skill_id: SkillId) -> Response:
    """GET /v1/skills/{id}."""
    return await _run(lambda: _skills(request).get(skill_id))


@v1.delete(
    "/skills/{skill_id}",
    operation_id="deleteSkill",
    tags=["skills"],
    status_code=204,
    summary="Delete a skill with its demonstrations and reproductions",
    response_class=Response,
    responses=problem_responses(401, 404, 422),
)
async def delete_skill(request: Request, skill_id: SkillId) -> Response:
    """DELETE /v1/skills/{id}."""
    outcome = await anyio.to_thread.run_sync(lambda: _skills(request).delete(skill_id))
    if outcome.ok:
        return Response(status_code=204)
    return Response(outcome.body, status_code=outcome.status, media_type=outcome.media_type)


@v1.post(
    "/skills/{skill_id}/demonstrations",
    operation_id="addDemonstrations",
    tags=["skills"],
    summary="Add demonstrations to a skill",
    responses={**ok(examples.DEMONSTRATIONS_ADDED), **problem_responses(401, 404, 413, 422)},
    openapi_extra=body_spec("Demonstration", examples.DEMO),
)
async def add_demonstrations(request: Request, skill_id: SkillId) -> Response:
    """POST /v1/skills/{id}/demonstrations: one Demonstration or a list of them."""
    body = await _chunks(request)
    return await _run(lambda: _skills(request).add_demonstrations(skill_id, body))


@v1.post(
    "/skills/{skill_id}/reproduce",
    operation_id="reproduceSkill",
    tags=["skills"],
    status_code=201,
    summary="Reproduce a skill and store the result",
    description="The body holds the rest of a Problem (constraints, obstacles, ...); its fields "
    "override the skill's defaults.",
    response_model=StoredReproduction,
    responses={**ok(examples.STORED, 201), **problem_responses(401, 404, 409, 413, 422, 503)},
    openapi_extra=body_spec("ProblemParameters", examples.SKILL_REPRODUCE),
)
async def reproduce_skill(
    request: Request, skill_id: SkillId, idempotency_key: IdempotencyKey = None
) -> Response:
    """POST /v1/skills/{id}/reproduce."""
    body = await request.body()
    scope = Abandonable(request.app.state.runtime.pool)  # a client that leaves stops its solve
    work = anyio.to_thread.run_sync(
        lambda: _skills(request).reproduce(skill_id, body, idempotency_key, solve=scope.run)
    )
    outcome = await unless_abandoned(request, work, scope.abandon)
    return outcome_response(outcome, 201 if outcome.ok else None)


@v1.get(
    "/skills/{skill_id}/reproductions",
    operation_id="listReproductions",
    tags=["skills"],
    summary="List a skill's stored reproductions (newest first, paginated)",
    response_model=ReproductionPage,
    responses={**ok(examples.REPRODUCTION_PAGE), **problem_responses(401, 404, 422)},
)
async def list_reproductions(
    request: Request,
    skill_id: SkillId,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=100)] = 20,
) -> Response:
    """GET /v1/skills/{id}/reproductions."""
    return await _run(lambda: _skills(request).reproductions(skill_id, offset, limit))


@v1.get(
    "/skills/{skill_id}/reproductions/{reproduction_id}",
    operation_id="getReproduction",
    tags=["skills"],
    summary="Get one stored reproduction",
    response_model=StoredReproduction,
    responses={**ok(examples.STORED), **problem_responses(401, 404, 422)},
)
async def get_reproduction(
    request: Request, skill_id: SkillId, reproduction_id: SkillId
) -> Response:
    """GET /v1/skills/{id}/reproductions/{reproduction_id}."""
    return await _run(lambda: _skills(request).reproduction(skill_id, reproduction_id))
