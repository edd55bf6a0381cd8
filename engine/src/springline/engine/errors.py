"""Exceptions the engine raises; the front ends map each to one problem document."""

from __future__ import annotations


class EngineError(Exception):
    """Base of every engine refusal."""


class InvalidProblemError(EngineError):
    """Input that passed the schema but cannot be solved as given (422, located)."""

    def __init__(self, errors: list[tuple[tuple[str | int, ...], str]]) -> None:
        self.errors = errors
        super().__init__("; ".join(f"{'.'.join(map(str, loc))}: {msg}" for loc, msg in errors))


class InfeasibleError(EngineError):
    """No reproduction satisfies the constraints (422, type ending in `infeasible`)."""

    def __init__(self, detail: str, constraints: list[str] | None = None) -> None:
        self.detail = detail
        self.constraints = constraints or []
        super().__init__(detail)


class SolverTimeoutError(EngineError):
    """The solver ran out of its time limit (503, type ending in `timeout`)."""


class SolverFailedError(EngineError):
    """No answer passed the KKT check, from the PIQP start or the Clarabel fallback (500)."""


class IllConditionedError(EngineError):
    """A problem within the wire's ranges whose answer double precision cannot certify
    (422, type ending in `ill-conditioned`), located at the inputs that cause it."""

    def __init__(
        self, detail: str, errors: list[tuple[tuple[str | int, ...], str]] | None = None
    ) -> None:
        self.detail = detail
        self.errors = errors or []
        super().__init__(detail)
