"""The engine operations' REST path without the framework's per-request machinery.

`POST /v1/reproduce`, `/v1/sensitivity` and `/v1/family` hand the raw body to the solver
pool and return what the worker wrote. FastAPI's routing, dependency solving and exception
layers cost such a request about 0.5 ms of the front end's CPU before it reaches a worker
(measured on this 2-core machine), so this ASGI layer answers those three routes itself,
with the same token check, body limit (the middleware around it) and metrics. FastAPI keeps
the same routes, which describe them in the OpenAPI document, and serves everything else.
"""

from __future__ import annotations

from typing import Any

from starlette.routing import BaseRoute

from ..app.problems import problem_for
from ..runtime import Runtime
from .auth import token_refusal
from .errors import BodyTooLarge, outcome_response, problem_response, refusal_response, too_large

OPERATIONS = ("reproduce", "sensitivity", "family")


class OperationsFastPath:
    """ASGI layer answering POST /v1/<operation> (see the module's docstring)."""

    def __init__(self, app: Any, runtime: Runtime, token: str | None, routes: list[BaseRoute]):
        self.app = app
        self.runtime = runtime
        self.token = token
        # the FastAPI routes themselves: the metrics name a request by its route's path
        by_path = {getattr(r, "path", None): r for r in routes}
        self.routes = {f"/v1/{name}": (name, by_path[f"/v1/{name}"]) for name in OPERATIONS}

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        hit = self.routes.get(scope["path"]) if scope["type"] == "http" else None
        if hit is None or scope["method"] != "POST" or scope.get("root_path"):
            await self.app(scope, receive, send)
            return
        name, route = hit
        scope["route"] = route
        authorization = next((v for k, v in scope["headers"] if k == b"authorization"), None)
        refusal = token_refusal(
            self.token, authorization.decode("latin-1") if authorization else None
        )
        if refusal is not None:
            await refusal_response(refusal)(scope, receive, send)
            return
        chunks: list[bytes] = []
        try:
            while True:
                message = await receive()
                if message["type"] == "http.disconnect":
                    return  # the client has gone: nothing to answer
                chunks.append(message.get("body", b""))
                if not message.get("more_body", False):
                    break
        except BodyTooLarge as exc:
            await problem_response(too_large(exc.limit))(scope, receive, send)
            return
        body = chunks[0] if len(chunks) == 1 else b"".join(chunks)
        try:
            outcome = await self.runtime.pool.solve(name, body)
        except Exception as exc:  # as the framework's last handler: a problem document
            await problem_response(problem_for(exc))(scope, receive, send)
            return
        await outcome_response(outcome)(scope, receive, send)
