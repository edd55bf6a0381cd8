"""HTTP refusals as problem documents: the exception handlers of the FastAPI app."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import Response
from starlette.exceptions import HTTPException as StarletteHTTPException

from springline.schemas import ErrorItem, ProblemDocument
from springline.schemas.errors import INVALID, NOT_FOUND

from ..app.problems import (
    HTTP_ERROR,
    PROBLEM_JSON,
    RETRY_AFTER,
    TOO_LARGE,
    OperationError,
    Outcome,
    problem_for,
)
from ..pool import abandoned_outcome
from .disconnect import ClientGone

TIMEOUT_HTTP = f"{HTTP_ERROR}-408"


class BodyTooLarge(Exception):
    """The request body passed the configured limit."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        super().__init__(f"the request body exceeds {limit} bytes")


class BodyTimeout(Exception):
    """The request body did not arrive in full within the configured time."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        super().__init__(f"the request body did not arrive within {timeout:g} s")


def problem_response(doc: ProblemDocument, headers: dict[str, str] | None = None) -> Response:
    """A response carrying a problem document with its own status (a 503 with Retry-After)."""
    if doc.status == 503:
        headers = {"Retry-After": str(RETRY_AFTER), **(headers or {})}
    return Response(
        doc.model_dump_json(exclude_none=True),
        status_code=doc.status,
        media_type=PROBLEM_JSON,
        headers=headers,
    )


def refusal_response(exc: OperationError) -> Response:
    """The response for a refusal (a 401 names the scheme it wants)."""
    headers = {"WWW-Authenticate": "Bearer"} if exc.status == 401 else None
    return problem_response(exc.problem, headers)


def outcome_response(outcome: Outcome, status: int | None = None) -> Response:
    """The response carrying what a solver worker answered (its bytes as they are); a 503
    (overloaded, timed out, shutting down) tells the client when to retry."""
    headers = {"Retry-After": str(RETRY_AFTER)} if outcome.status == 503 else None
    return Response(
        outcome.body,
        status_code=status or outcome.status,
        media_type=outcome.media_type,
        headers=headers,
    )


def too_large(limit: int) -> ProblemDocument:
    """413 for a body past the limit."""
    return ProblemDocument(
        type=TOO_LARGE,
        title="Payload too large",
        status=413,
        detail=f"the request body exceeds the limit of {limit} bytes",
        errors=[ErrorItem(loc=["body"], msg=f"more than {limit} bytes")],
    )


def install(app: FastAPI) -> None:
    """Register the handlers that turn every refusal into a problem document."""

    @app.exception_handler(OperationError)
    async def _operation(_: Request, exc: OperationError) -> Response:
        return refusal_response(exc)

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> Response:
        items = [
            ErrorItem(loc=list(e.get("loc", ())), msg=str(e.get("msg", ""))) for e in exc.errors()
        ]
        first = items[0] if items else None
        detail = f"{'.'.join(map(str, first.loc))}: {first.msg}" if first else "invalid request"
        return problem_response(
            ProblemDocument(
                type=INVALID, title="Invalid input", status=422, detail=detail, errors=items
            )
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(_: Request, exc: StarletteHTTPException) -> Response:
        kind = NOT_FOUND if exc.status_code == 404 else f"{HTTP_ERROR}-{exc.status_code}"
        title = {404: "Not found", 405: "Method not allowed"}.get(exc.status_code, "HTTP error")
        return problem_response(
            ProblemDocument(type=kind, title=title, status=exc.status_code, detail=str(exc.detail)),
            dict(exc.headers) if exc.headers else None,
        )

    @app.exception_handler(BodyTooLarge)
    async def _too_large(_: Request, exc: BodyTooLarge) -> Response:
        return problem_response(too_large(exc.limit))

    @app.exception_handler(BodyTimeout)
    async def _body_timeout(_: Request, exc: BodyTimeout) -> Response:
        doc = ProblemDocument(
            type=TIMEOUT_HTTP,
            title="Request timeout",
            status=408,
            detail=f"the request body did not arrive within {exc.timeout:g} s",
            errors=[ErrorItem(loc=["body"], msg=f"not received within {exc.timeout:g} s")],
        )
        return problem_response(doc, {"Connection": "close"})

    @app.exception_handler(ClientGone)
    async def _client_gone(_: Request, exc: ClientGone) -> Response:
        return outcome_response(abandoned_outcome())

    @app.exception_handler(Exception)
    async def _unexpected(_: Request, exc: Exception) -> Response:
        return problem_response(problem_for(exc))
