"""The FastAPI application: routes, problem-document errors, auth, metrics and limits."""

from __future__ import annotations

import asyncio
import gc
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi_offline import FastAPIOffline

from springline.schemas import (
    Demonstration,
    FamilyRequest,
    Problem,
    ProblemDocument,
    SensitivityRequest,
)
from springline.schemas.service import ProblemParameters, SkillCreate

from ..metrics import watch_loop_lag
from ..runtime import Runtime
from ..settings import Settings
from . import errors
from . import skills as _skills  # noqa: F401  (registers the skill routes on v1)
from .middleware import BodyLimitMiddleware, BodyTimeoutMiddleware, MetricsMiddleware
from .routes import TAGS, health, v1

_BODY_MODELS = (
    Problem,
    SensitivityRequest,
    FamilyRequest,
    SkillCreate,
    ProblemParameters,
    Demonstration,
    ProblemDocument,
)


def create_app(settings: Settings | None = None, runtime: Runtime | None = None) -> FastAPI:
    """The service app; its lifespan starts the solver pool, the store and zenoh."""
    settings = settings or Settings()
    rt = runtime or Runtime(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        rt.start()
        # everything built so far lives as long as the process: keep it out of the cyclic
        # collector's scans, so that its pauses under load stay short
        gc.collect()
        gc.freeze()
        lag = asyncio.ensure_future(watch_loop_lag(rt.metrics))
        try:
            yield
        finally:
            lag.cancel()
            rt.close()

    # Swagger UI at /docs and ReDoc at /redoc from the files fastapi-offline bundles: they
    # load with no network (robot labs are often offline)
    app = FastAPIOffline(
        title="Springline",
        version=rt.version,
        summary="Confidence-based skill reproduction through perturbation analysis.",
        description="Every refusal is an RFC 9457 problem document (`application/problem+json`) "
        "naming the offending input. The same JSON travels over REST, zenoh and the CLI.",
        lifespan=lifespan,
        openapi_tags=TAGS,
        # a redirect to the slash-less path would echo the request's Host header back
        redirect_slashes=False,
    )
    app.state.runtime = rt
    app.state.token = settings.auth_token
    errors.install(app)
    app.include_router(v1)
    app.include_router(health)
    # the last added runs first: metrics around the body limit and deadline around the routes
    app.add_middleware(BodyTimeoutMiddleware, timeout=settings.timeout_body)
    app.add_middleware(BodyLimitMiddleware, limit=settings.max_body_bytes)
    app.add_middleware(MetricsMiddleware, metrics=rt.metrics)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


def _openapi(app: FastAPI) -> dict[str, Any]:
    """FastAPI's document plus the JSON Schema of the raw-body request models."""
    if app.openapi_schema:
        return app.openapi_schema
    doc = get_openapi(
        title=app.title,
        version=app.version,
        summary=app.summary,
        description=app.description,
        routes=app.routes,
        tags=app.openapi_tags,
    )
    components = doc.setdefault("components", {}).setdefault("schemas", {})
    for model in _BODY_MODELS:
        schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
        for name, sub in schema.pop("$defs", {}).items():
            components.setdefault(name, sub)
        components[model.__name__] = schema
    app.openapi_schema = doc
    return doc
