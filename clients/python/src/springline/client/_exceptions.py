"""The SDK's one exception tree; every refusal carries the service's problem document.

    SpringlineError
    ├── TransportError              the call did not complete
    │   ├── ConnectError            no connection to the service
    │   ├── RequestTimeout          no answer within the client's timeout
    │   └── NoServiceError          zenoh: no service answered (`.keys`, `.endpoints`, `.waited`)
    └── ProblemError                the service answered with a problem document (`.problem`)
        ├── InvalidInputError       422 invalid input (also 400)
        │   └── PayloadTooLargeError  413
        ├── InfeasibleError         422 whose type ends in `infeasible` (`.constraints`)
        ├── AuthenticationError     401, 403
        ├── NotFoundError           404
        ├── ConflictError           409 (an Idempotency-Key reused with another request)
        ├── SolverTimeoutError      503 whose type ends in `timeout`
        ├── ServiceUnavailableError 503 otherwise (overloaded, starting, shutting down)
        └── ServerError             500 and any other status

A zenoh mode that cannot work with the endpoints raises `TopologyError` (a `ValueError`,
from `springline.schemas.topology`, exported here too) before any call: a usage error, not a
`SpringlineError`.

`error_for(problem)` is the one place that maps a problem document (from HTTP or from a zenoh
error reply) to its exception class.
"""

from __future__ import annotations

from springline.schemas import ProblemDocument


class SpringlineError(Exception):
    """Base of every SDK error."""


class TransportError(SpringlineError):
    """The call did not complete: nothing is known about the request's effect."""


class ConnectError(TransportError):
    """The service could not be reached."""


class RequestTimeout(TransportError):
    """No answer arrived within the client's timeout."""


class NoServiceError(TransportError):
    """Zenoh: no queryable answered the key (no live service reachable from the session).

    `keys` are the keys queried (in order), `endpoints` where the session connects (empty
    for a session the caller opened), `waited` the seconds the call spent trying and
    `timeout` each query's limit."""

    def __init__(
        self,
        keys: list[str],
        endpoints: list[str],
        waited: float,
        timeout: float,
    ) -> None:
        self.keys = list(keys)
        self.endpoints = list(endpoints)
        self.waited = waited
        self.timeout = timeout
        tried = ", ".join(dict.fromkeys(self.keys))
        where = "zenoh " + ", ".join(self.endpoints) if self.endpoints else "the given session"
        count = len(self.keys)
        super().__init__(
            f"no service answered {tried} over {where}: {count} "
            f"{'query' if count == 1 else 'queries'} (up to {timeout:g} s each) in "
            f"{waited:.2f} s; is a service running and reachable from there?"
        )


class ProblemError(SpringlineError):
    """The service refused the request; `problem` is its RFC 9457 problem document."""

    def __init__(self, problem: ProblemDocument) -> None:
        self.problem = problem
        super().__init__(f"{problem.status} {problem.title}: {problem.detail}")

    @property
    def status(self) -> int:
        """The HTTP status of the refusal."""
        return self.problem.status

    @property
    def errors(self) -> list[tuple[tuple[str | int, ...], str]]:
        """The located errors as (loc, message) pairs."""
        return [(tuple(e.loc), e.msg) for e in self.problem.errors]


class InvalidInputError(ProblemError):
    """The request is malformed or breaks a limit (422); `errors` name the locations."""


class PayloadTooLargeError(InvalidInputError):
    """The request body is larger than the service accepts (413)."""


class InfeasibleError(ProblemError):
    """No reproduction satisfies the constraints; `constraints` names those involved."""

    @property
    def constraints(self) -> list[str]:
        """Ids of the constraints involved."""
        return list(self.problem.constraints or [])


class AuthenticationError(ProblemError):
    """The bearer token is missing or wrong."""


class NotFoundError(ProblemError):
    """No such skill, reproduction or route."""


class ConflictError(ProblemError):
    """An Idempotency-Key was reused with a different request."""


class SolverTimeoutError(ProblemError):
    """The solve ran past the service's time limit (503 timeout)."""


class ServiceUnavailableError(ProblemError):
    """The service cannot take the request now (overloaded, starting); safe to retry later."""


class ServerError(ProblemError):
    """The service failed (500 or another unexpected status)."""


def error_for(problem: ProblemDocument) -> ProblemError:
    """The exception for a problem document (the SDK's only status-to-class mapping)."""
    status, kind = problem.status, problem.type
    cls: type[ProblemError]
    if kind.endswith("infeasible"):
        cls = InfeasibleError
    elif kind.endswith("timeout"):
        cls = SolverTimeoutError
    elif status == 413:
        cls = PayloadTooLargeError
    elif status in (400, 422):
        cls = InvalidInputError
    elif status in (401, 403):
        cls = AuthenticationError
    elif status == 404:
        cls = NotFoundError
    elif status == 409:
        cls = ConflictError
    elif status == 503:
        cls = ServiceUnavailableError
    else:
        cls = ServerError
    return cls(problem)


def problem_from_bytes(status: int, body: bytes) -> ProblemDocument:
    """Parse a problem document; a body that is not one still yields a document."""
    try:
        return ProblemDocument.model_validate_json(body)
    except ValueError:
        text = body[:500].decode(errors="replace")
        return ProblemDocument(
            type="about:blank", title=f"HTTP {status}", status=status, detail=text
        )
