"""Optional bearer-token authentication for the REST routes under `/v1`."""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from ..app.problems import UNAUTHORIZED, OperationError

_bearer = HTTPBearer(auto_error=False, description="Required when the service has a token.")


async def require_token(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """Refuse with 401 unless the request carries the service's token (when it has one)."""
    token: str | None = request.app.state.token
    if token is None:
        return
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise OperationError.make(401, UNAUTHORIZED, "Unauthorized", "a bearer token is required")
    if not secrets.compare_digest(credentials.credentials.encode(), token.encode()):
        raise OperationError.make(401, UNAUTHORIZED, "Unauthorized", "the bearer token is wrong")
