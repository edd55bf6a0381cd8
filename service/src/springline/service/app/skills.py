"""Skill operations shared by REST and zenoh: validate, solve through the pool, store once.

Every method blocks (call it from a worker thread, never from an event loop) and returns an
`Outcome`; nothing here raises.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from pydantic import TypeAdapter

from springline.schemas import Demonstration
from springline.schemas.service import Limits, ProblemParameters, SkillCreate

from ..store import IdempotencyConflict, SkillStore
from ..store.store import SkillNotFound, fingerprint
from .problems import CONFLICT, INVALID, OperationError, Outcome, not_found, outcome_for

Solve = Callable[[str, bytes], Outcome]
"""Runs one engine operation (name, JSON payload) to its Outcome, e.g. `SolverPool.run`."""

_DEMOS = TypeAdapter(Demonstration | list[Demonstration])


class SkillService:
    """The skill use cases over one store and one way to solve."""

    def __init__(self, store: SkillStore, solve: Solve, limits: Limits) -> None:
        self.store = store
        self.solve = solve
        self.limits = limits

    def _guard(self, action: Callable[[], Outcome], skill_id: str | None = None) -> Outcome:
        try:
            return action()
        except SkillNotFound as exc:
            return outcome_for(not_found("skill", str(exc.args[0]) if exc.args else skill_id or ""))
        except IdempotencyConflict as exc:
            return outcome_for(
                OperationError.make(
                    409,
                    CONFLICT,
                    "Idempotency-Key reused",
                    f"Idempotency-Key {exc.args[0]!r} was used before with a different request",
                )
            )
        except Exception as exc:
            return outcome_for(exc)

    # -- skills -----------------------------------------------------------------------------------

    def create(self, payload: bytes, idempotency_key: str | None = None) -> Outcome:
        """Store a new skill; 201 with the Skill. A retried key returns the first Skill."""

        def action() -> Outcome:
            create = SkillCreate.model_validate_json(payload)
            self._check_demos(create.demonstrations, ("demonstrations",))
            fp = fingerprint(create.model_dump_json())

            def write(conn: Any) -> tuple[int, bytes]:
                skill = self.store.insert_skill(conn, create)
                return 201, skill.model_dump_json(exclude_none=True).encode()

            stored = self.store.idempotent("skills.create", idempotency_key, fp, write)
            return Outcome(stored.status, stored.body)

        return self._guard(action)

    def list(self, offset: int = 0, limit: int = 50) -> Outcome:
        """One page of skills."""
        return self._guard(
            lambda: Outcome(200, self.store.list_skills(offset, limit).model_dump_json().encode())
        )

    def get(self, skill_id: str) -> Outcome:
        """One skill with its demonstrations."""
        return self._guard(
            lambda: Outcome(
                200, self.store.get_skill(skill_id).model_dump_json(exclude_none=True).encode()
            ),
            skill_id,
        )

    def delete(self, skill_id: str) -> Outcome:
        """Delete a skill; 200 with `{"id", "deleted": true}`, 404 when absent."""

        def action() -> Outcome:
            if not self.store.delete_skill(skill_id):
                raise SkillNotFound(skill_id)
            return Outcome(200, json.dumps({"id": skill_id, "deleted": True}).encode())

        return self._guard(action, skill_id)

    def add_demonstrations(self, skill_id: str, payload: bytes) -> Outcome:
        """Append one demonstration or a list of them; 200 with the new count."""

        def action() -> Outcome:
            parsed = _DEMOS.validate_json(payload)
            demos = parsed if isinstance(parsed, list) else [parsed]
            self._check_demos(demos, ())
            try:
                count = self.store.add_demonstrations(skill_id, demos)
            except ValueError as exc:
                raise OperationError.make(
                    422, INVALID, "Invalid input", str(exc), [(("points",), str(exc))]
                ) from exc
            return Outcome(200, json.dumps({"id": skill_id, "demonstrations": count}).encode())

        return self._guard(action, skill_id)

    # -- reproductions ----------------------------------------------------------------------------

    def reproduce(
        self, skill_id: str, payload: bytes, idempotency_key: str | None = None
    ) -> Outcome:
        """Solve the skill with the request's parameters over its defaults; store and return it.

        201 with the StoredReproduction; a retried key returns the first one and solves nothing.
        """

        def action() -> Outcome:
            params = ProblemParameters.model_validate_json(payload or b"{}")
            request = params.set_fields()
            fp = fingerprint(skill_id, json.dumps(request, sort_keys=True))
            scope = f"skills.reproduce:{skill_id}"
            if idempotency_key is not None:
                earlier = self.store.replay(scope, idempotency_key, fp)
                if earlier is not None:
                    return Outcome(earlier.status, earlier.body)
            skill = self.store.get_skill(skill_id)
            problem = {
                **skill.defaults,
                **request,
                "demonstrations": [d.model_dump(mode="json") for d in skill.demonstrations],
            }
            outcome = self.solve("reproduce", json.dumps(problem).encode())
            if not outcome.ok:
                return outcome

            def write(conn: Any) -> tuple[int, bytes]:
                return 201, self.store.insert_reproduction(conn, skill_id, request, outcome.body)

            stored = self.store.idempotent(scope, idempotency_key, fp, write)
            return Outcome(stored.status, stored.body)

        return self._guard(action, skill_id)

    def reproductions(self, skill_id: str, offset: int = 0, limit: int = 20) -> Outcome:
        """One page of the skill's stored reproductions."""
        return self._guard(
            lambda: Outcome(
                200,
                self.store.list_reproductions(skill_id, offset, limit)
                .model_dump_json(exclude_none=True)
                .encode(),
            ),
            skill_id,
        )

    def reproduction(self, skill_id: str, reproduction_id: str) -> Outcome:
        """One stored reproduction."""
        return self._guard(
            lambda: Outcome(200, self.store.get_reproduction(skill_id, reproduction_id)),
            skill_id,
        )

    # -- limits -----------------------------------------------------------------------------------

    def _check_demos(self, demos: list[Demonstration], loc: tuple[str | int, ...]) -> None:
        lim = self.limits
        errors: list[tuple[tuple[str | int, ...], str]] = []
        if len(demos) > lim.max_demonstrations:
            errors.append(
                (loc, f"{len(demos)} demonstrations exceed the limit of {lim.max_demonstrations}")
            )
        if demos and demos[0].dim > lim.max_dimensions:
            errors.append(
                (
                    (*loc, 0, "points", 0),
                    f"{demos[0].dim} dimensions exceed the limit of {lim.max_dimensions}",
                )
            )
        points = sum(len(d.points) for d in demos)
        if points > lim.max_points:
            errors.append((loc, f"{points} points exceed the limit of {lim.max_points}"))
        if errors:
            raise OperationError.make(422, INVALID, "Request too large", errors[0][1], errors)
