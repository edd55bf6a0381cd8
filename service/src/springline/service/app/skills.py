"""Skill operations shared by REST and zenoh: validate, solve through the pool, store once.

Every method blocks (call it from a worker thread, never from an event loop) and returns an
`Outcome`; nothing here raises. Skill documents are validated in a solver worker
(`skill_docs`) and stored and served as the JSON text they arrived as, canonicalised: the
front end parses none of it (a large skill would hold its GIL, and /healthz, for long).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from springline.schemas.service import Limits, ProblemParameters

from ..memory import Activity
from ..store import IdempotencyConflict, SkillStore
from ..store.store import SkillFull, SkillNotFound, fingerprint
from ..worker import Payload
from .problems import CONFLICT, INVALID, OperationError, Outcome, not_found, outcome_for
from .skill_docs import Prepared

Solve = Callable[[str, Payload], Outcome]
"""Runs one operation (name, JSON payload whole or in parts) to its Outcome, e.g.
`SolverPool.run`."""

MAX_OFFSET = 10**9
"""Largest page offset (REST and zenoh alike; a larger one would overflow the database's
integers)."""


class SkillService:
    """The skill use cases over one store and one way to solve."""

    def __init__(
        self, store: SkillStore, solve: Solve, limits: Limits, activity: Activity | None = None
    ) -> None:
        self.store = store
        self.solve = solve
        self.limits = limits
        self.activity = activity or Activity()  # large documents in flight (heap trimmer)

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
        except SkillFull as exc:
            return outcome_for(
                OperationError.make(
                    422,
                    INVALID,
                    "Skill too large",
                    f"demonstrations: {exc}",
                    [(("demonstrations",), str(exc))],
                )
            )
        except Exception as exc:
            return outcome_for(exc)

    # -- skills -----------------------------------------------------------------------------------

    def create(self, payload: Payload, idempotency_key: str | None = None) -> Outcome:
        """Store a new skill; 201 with the Skill. A retried key returns the first Skill."""

        def action() -> Outcome:
            checked = self.solve("skill.create", payload)  # validated in a worker
            if not checked.ok:
                return checked
            prepared = Prepared.decode(checked.body)
            fp = fingerprint(checked.body)

            def write(conn: Any) -> tuple[int, bytes]:
                return 201, self.store.insert_prepared_skill(
                    conn, prepared.header, prepared.demonstrations
                )

            stored = self.store.idempotent("skills.create", idempotency_key, fp, write)
            return Outcome(stored.status, stored.body)

        with self.activity.running():
            return self._guard(action)

    def list(self, offset: int = 0, limit: int = 50) -> Outcome:
        """One page of skills."""
        return self._guard(
            lambda: Outcome(200, self.store.list_skills(offset, limit).model_dump_json().encode())
        )

    def get(self, skill_id: str) -> Outcome:
        """One skill with its demonstrations."""
        with self.activity.running():
            return self._guard(lambda: Outcome(200, self.store.get_skill_json(skill_id)), skill_id)

    def delete(self, skill_id: str) -> Outcome:
        """Delete a skill; 200 with `{"id", "deleted": true}`, 404 when absent."""

        def action() -> Outcome:
            if not self.store.delete_skill(skill_id):
                raise SkillNotFound(skill_id)
            return Outcome(200, json.dumps({"id": skill_id, "deleted": True}).encode())

        return self._guard(action, skill_id)

    def add_demonstrations(self, skill_id: str, payload: Payload) -> Outcome:
        """Append one demonstration or a non-empty list of them; 200 with the new count. The
        skill's totals stay within the limits on demonstrations and points (a batch that
        would pass one is refused whole, 422)."""

        def action() -> Outcome:
            checked = self.solve("skill.demonstrations", payload)  # validated in a worker
            if not checked.ok:
                return checked
            prepared = Prepared.decode(checked.body)
            try:
                count = self.store.add_prepared_demonstrations(
                    skill_id,
                    prepared.header["dim"],
                    prepared.demonstrations,
                    prepared.header["points"],
                    max_demonstrations=self.limits.max_demonstrations,
                    max_points=self.limits.max_points,
                )
            except ValueError as exc:
                raise OperationError.make(
                    422, INVALID, "Invalid input", str(exc), [(("points",), str(exc))]
                ) from exc
            return Outcome(200, json.dumps({"id": skill_id, "demonstrations": count}).encode())

        with self.activity.running():
            return self._guard(action, skill_id)

    # -- reproductions ----------------------------------------------------------------------------

    def reproduce(
        self,
        skill_id: str,
        payload: bytes,
        idempotency_key: str | None = None,
        solve: Solve | None = None,
    ) -> Outcome:
        """Solve the skill with the request's parameters over its defaults; store and return it.

        201 with the StoredReproduction; a retried key returns the first one and solves nothing.
        `solve` replaces the service's (e.g. one its caller can abandon).
        """
        run = solve or self.solve

        def action() -> Outcome:
            params = ProblemParameters.model_validate_json(payload or b"{}", strict=True)
            request = params.set_fields()
            fp = fingerprint(skill_id, json.dumps(request, sort_keys=True))
            scope = f"skills.reproduce:{skill_id}"
            if idempotency_key is not None:
                earlier = self.store.replay(scope, idempotency_key, fp)
                if earlier is not None:
                    return Outcome(earlier.status, earlier.body)
            parts = self.store.skill_parts(skill_id)
            # the Problem's JSON with the stored demonstrations spliced in, unparsed, in
            # parts (the worker joins them: no copy of the whole document here)
            head = json.dumps({**parts.defaults, **request}).encode()[:-1]
            sep = b"," if len(head) > 1 else b""
            problem = [head + sep + b'"demonstrations":[']
            for i, demo in enumerate(parts.demonstrations):
                problem.append(demo.encode() if i == 0 else b"," + demo.encode())
            problem.append(b"]}")
            outcome = run("reproduce", problem)
            if not outcome.ok:
                return outcome

            def write(conn: Any) -> tuple[int, bytes]:
                return 201, self.store.insert_reproduction(conn, skill_id, request, outcome.body)

            stored = self.store.idempotent(scope, idempotency_key, fp, write)
            return Outcome(stored.status, stored.body)

        with self.activity.running():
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
