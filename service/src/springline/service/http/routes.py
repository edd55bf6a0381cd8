"""REST routes for the engine operations, limits and health."""

from __future__ import annotations

import asyncio
from typing import Any

from fastapi import APIRouter, Depends, Request
from fastapi.responses import Response

from springline.schemas import FamilyResult, ProblemDocument, Reproduction, SensitivityResult
from springline.schemas.service import Health, Limits

from ..app.problems import JSON
from ..runtime import Runtime
from . import examples
from .auth import require_token
from .disconnect import unless_abandoned
from .errors import outcome_response

v1 = APIRouter(prefix="/v1", dependencies=[Depends(require_token)])
health = APIRouter(tags=["health"])

TAGS = [
    {"name": "operations", "description": "Solve a problem, analyse a constraint's "
     "perturbation, reproduce at several confidence levels; the limits in force."},
    {"name": "skills", "description": "The skill store: skills (demonstrations with default "
     "parameters) and their stored reproductions."},
    {"name": "health", "description": "Liveness, readiness and Prometheus metrics."},
]  # fmt: skip
"""The OpenAPI tags, in the order the docs show them (each route names one)."""


def problem_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI entries for the problem documents a route may answer with."""
    samples = {
        401: None,
        404: None,
        409: None,
        413: None,
        422: {"invalid": {"value": examples.INVALID}, "infeasible": {"value": examples.INFEASIBLE}},
        503: {"timeout": {"value": examples.TIMEOUT}},
    }
    out: dict[int | str, dict[str, Any]] = {}
    for s in statuses:
        content: dict[str, Any] = {"schema": {"$ref": "#/components/schemas/ProblemDocument"}}
        if samples.get(s):
            content["examples"] = samples[s]
        out[s] = {"model": ProblemDocument, "content": {"application/problem+json": content}}
    return out


def body_spec(schema: str, example: dict[str, Any]) -> dict[str, Any]:
    """An OpenAPI requestBody naming a component schema, with an example."""
    return {
        "requestBody": {
            "required": True,
            "content": {
                "application/json": {
                    "schema": {"$ref": f"#/components/schemas/{schema}"},
                    "example": example,
                }
            },
        }
    }


def ok(example: dict[str, Any], status: int = 200) -> dict[int | str, dict[str, Any]]:
    """The OpenAPI entry of a success with its example."""
    return {status: {"content": {JSON: {"example": example}}}}


def runtime(request: Request) -> Runtime:
    """The service runtime of the app serving `request`."""
    return request.app.state.runtime


async def _operate(request: Request, name: str) -> Response:
    """Hand the raw body to the solver pool; the worker validates, solves and serialises.
    A client that disconnects first abandons the solve (its worker is freed)."""
    body = await request.body()
    outcome = await unless_abandoned(request, runtime(request).pool.solve(name, body))
    return outcome_response(outcome)


_ERRORS = problem_responses(401, 413, 422, 503)


@v1.post(
    "/reproduce",
    operation_id="reproduce",
    tags=["operations"],
    summary="Solve a problem",
    description="Reproduce the demonstrations under the constraints: the reproduction, every "
    "dual, the confidence and the clearance.",
    response_model=Reproduction,
    responses={**ok(examples.REPRODUCTION), **_ERRORS},
    openapi_extra=body_spec("Problem", examples.PROBLEM),
)
async def reproduce(request: Request) -> Response:
    """POST /v1/reproduce."""
    return await _operate(request, "reproduce")


@v1.post(
    "/sensitivity",
    operation_id="sensitivity",
    tags=["operations"],
    summary="Perturbation analysis of one constraint",
    response_model=SensitivityResult,
    responses={**ok(examples.SENSITIVITY_RESULT), **_ERRORS},
    openapi_extra=body_spec("SensitivityRequest", examples.SENSITIVITY),
)
async def sensitivity(request: Request) -> Response:
    """POST /v1/sensitivity."""
    return await _operate(request, "sensitivity")


@v1.post(
    "/family",
    operation_id="family",
    tags=["operations"],
    summary="Reproductions at several obstacle confidence levels",
    response_model=FamilyResult,
    responses={**ok(examples.FAMILY_RESULT), **_ERRORS},
    openapi_extra=body_spec("FamilyRequest", examples.FAMILY),
)
async def family(request: Request) -> Response:
    """POST /v1/family."""
    return await _operate(request, "family")


@v1.get(
    "/limits",
    operation_id="getLimits",
    tags=["operations"],
    summary="The limits this service enforces",
    response_model=Limits,
    responses={**ok(examples.LIMITS), **problem_responses(401)},
)
async def limits(request: Request) -> Response:
    """GET /v1/limits."""
    return Response(runtime(request).limits.model_dump_json(), media_type=JSON)


@health.head("/healthz", include_in_schema=False)  # load balancers probe with HEAD
@health.get(
    "/healthz",
    operation_id="getHealth",
    summary="Liveness (never waits for the solver)",
    response_model=Health,
    responses=ok(examples.HEALTH),
)
async def healthz(request: Request) -> Response:
    """The process answers; the pool's state is reported, never waited for."""
    return Response(runtime(request).health().model_dump_json(exclude_none=True), media_type=JSON)


@health.head("/readyz", include_in_schema=False)
@health.get(
    "/readyz",
    operation_id="getReadiness",
    summary="Readiness: a solver worker warm, zenoh up and the store reachable",
    response_model=Health,
    responses={**ok(examples.HEALTH), 503: {"model": Health, "description": "Not ready yet."}},
)
async def readyz(request: Request) -> Response:
    """200 when ready to serve solves, 503 otherwise."""
    rt = runtime(request)
    state = await asyncio.to_thread(rt.health, check_store=True)
    return Response(
        state.model_dump_json(exclude_none=True),
        status_code=200 if state.ready else 503,
        media_type=JSON,
    )


@health.get(
    "/metrics",
    operation_id="getMetrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={
        200: {
            "content": {
                "text/plain": {
                    "schema": {"type": "string"},
                    "example": "springline_queue_depth 0.0\nspringline_workers 2.0\n",
                }
            }
        }
    },
)
async def metrics(request: Request) -> Response:
    """Request counts, latencies, solve times, queue depth."""
    m = runtime(request).metrics
    return Response(m.render(), media_type=m.content_type)
