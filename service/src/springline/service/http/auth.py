"""Optional bearer-token authentication for the REST routes under `/v1`."""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from ..app.problems import UNAUTHORIZED, OperationError

_bearer = HTTPBearer(auto_error=False, description="Required when the service has a token.")


def token_refusal(token: str | None, authorization: str | None) -> OperationError | None:
    """The 401 for a request whose `Authorization` header does not carry `token` (None when
    the service has no token, or the header carries it). One check for every REST path."""
    if token is None:
        return None
    scheme, _, given = (authorization or "").partition(" ")
    if scheme.lower() != "bearer" or not given:
        return OperationError.make(401, UNAUTHORIZED, "Unauthorized", "a bearer token is required")
    if not secrets.compare_digest(given.encode(), token.encode()):
        return OperationError.make(401, UNAUTHORIZED, "Unauthorized", "the bearer token is wrong")
    return None


async def require_token(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """Refuse with 401 unless the request carries the service's token (when it has one);
    `credentials` declares the scheme in the OpenAPI document."""
    refusal = token_refusal(request.app.state.token, request.headers.get("authorization"))
    if refusal is not None:
        raise refusal
