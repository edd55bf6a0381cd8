"""The zenoh front end: queryables for the operations and the skills, in the service process.

Keys (ARCHITECTURE.md): `springline/v1/{reproduce,sensitivity,family}` and
`springline/v1/skills/...` are declared `complete`, so with several instances on one network a
querier using the default target gets one answer; every instance also serves the same keys under
`springline/v1/instances/<instance>/...` so clients can pick one among the live instances that
the liveliness tokens `springline/v1/alive/service/<instance>` report. Errors travel as
`reply_err` carrying the problem document (`application/problem+json`).

Callbacks run on zenoh threads and never block: solves go to the pool and are answered from its
done-callback; store operations run on a small thread pool with a bounded backlog (past it a
query is answered 503, a batch refused). Payloads are bounded as on REST: past
`max_body_bytes` a query is answered 413 (and zenoh itself drops a message past twice that,
`transport/link/rx/max_message_size`, before it is buffered whole). Demonstrations published
on `skills/<id>/demonstrations` that are refused (too large, the skill full, invalid) are
reported on `skills/<id>/refusals` as a `DemonstrationsRefusal`, never dropped in silence.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import zenoh

from springline.schemas import ProblemDocument
from springline.schemas.service import DemonstrationsRefusal, Health
from springline.schemas.topology import TopologyError

from .app.problems import (
    INVALID,
    OVERLOADED,
    TOO_LARGE,
    OperationError,
    Outcome,
    not_found,
    outcome_for,
)
from .app.skills import MAX_OFFSET, SkillService
from .metrics import Metrics
from .pool import SolverPool
from .settings import Settings
from .zenoh_session import check_session, session_config

log = logging.getLogger("springline.service.zenoh")

PREFIX = "springline/v1"
OPERATIONS = ("reproduce", "sensitivity", "family")
JSON = zenoh.Encoding.APPLICATION_JSON
PROBLEM = zenoh.Encoding("application/problem+json")
MAX_BACKLOG = 64
"""Skill queries and demonstration batches waiting for or in the front end's store threads."""


class ZenohFrontEnd:
    """One zenoh session serving the service's keys until `close()`: solves go to `pool`,
    skill operations to `skills`; `health(check_store=...)` reports the process's state."""

    def __init__(
        self,
        settings: Settings,
        *,
        pool: SolverPool,
        skills: SkillService,
        metrics: Metrics,
        health: Callable[..., Health],
    ) -> None:
        self.settings = settings
        self.pool = pool
        self.skills = skills
        self.metrics = metrics
        self.health = health
        self.limits = pool.limits
        self.instance = settings.instance
        self.session: zenoh.Session | None = None
        self._entities: list[Any] = []
        self._executor = ThreadPoolExecutor(max_workers=8, thread_name_prefix="springline-zenoh")
        self._backlog = threading.BoundedSemaphore(MAX_BACKLOG)  # skill jobs queued or running
        self._refusal_seq = 0
        self._refusal_lock = threading.Lock()

    def start(self) -> ZenohFrontEnd:
        """Open the session and declare every queryable, the subscriber and the token."""
        cfg = session_config(self.settings)
        self.session = s = zenoh.open(cfg)
        try:
            check_session(cfg, s)
        except TopologyError:
            self.close()
            raise
        mine = f"{PREFIX}/instances/{self.instance}"
        for name in OPERATIONS:
            handler = self._operation_handler(name)
            self._entities.append(s.declare_queryable(f"{PREFIX}/{name}", handler, complete=True))
            self._entities.append(s.declare_queryable(f"{mine}/{name}", handler, complete=True))
        for base in (PREFIX, mine):
            self._entities.append(
                s.declare_queryable(f"{base}/limits", self._on_limits, complete=True)
            )
            self._entities.append(
                s.declare_queryable(f"{base}/health", self._on_health, complete=True)
            )
            # `skills/**` also matches `skills` itself (list and create).
            self._entities.append(
                s.declare_queryable(f"{base}/skills/**", self._on_skills, complete=True)
            )
        self._entities.append(
            s.declare_subscriber(f"{PREFIX}/skills/*/demonstrations", self._on_demonstrations)
        )
        self._entities.append(
            s.liveliness().declare_token(f"{PREFIX}/alive/service/{self.instance}")
        )
        log.info("zenoh front end up as instance %s", self.instance)
        return self

    def close(self) -> None:
        """Undeclare everything and close the session."""
        for entity in reversed(self._entities):
            with contextlib.suppress(Exception):  # already gone with the session
                entity.undeclare()
        self._entities.clear()
        self._executor.shutdown(wait=True, cancel_futures=True)
        if self.session is not None:
            self.session.close()
            self.session = None

    # -- replies --------------------------------------------------------------------------------

    def _reply(self, query: zenoh.Query, outcome: Outcome, route: str, started: float) -> None:
        try:
            if outcome.ok:
                query.reply(query.key_expr, outcome.body, encoding=JSON)
            else:
                query.reply_err(outcome.body, encoding=PROBLEM)
        except Exception:
            log.exception("zenoh reply on %s failed", query.key_expr)
        finally:
            query.drop()
            self.metrics.observe_request(
                "zenoh", route, outcome.status, time.perf_counter() - started
            )

    # -- operations -----------------------------------------------------------------------------

    def _too_large(self, size: int) -> Outcome | None:
        """413 for a payload past the body limit (as REST answers), else None."""
        most = self.limits.max_body_bytes
        if size <= most:
            return None
        return outcome_for(
            OperationError.make(
                413,
                TOO_LARGE,
                "Payload too large",
                f"the payload of {size} bytes exceeds the limit of {most} bytes",
                [(("payload",), f"more than {most} bytes")],
            )
        )

    def _operation_handler(self, name: str) -> Any:
        def handler(query: zenoh.Query) -> None:
            started = time.perf_counter()
            size = len(query.payload) if query.payload is not None else 0
            refusal = self._too_large(size)
            if refusal is not None:
                self._reply(query, refusal, name, started)
                return
            payload = query.payload.to_bytes() if query.payload is not None else b""
            future = self.pool.submit(name, payload)
            future.add_done_callback(lambda f: self._reply(query, f.result(), name, started))

        return handler

    def _on_limits(self, query: zenoh.Query) -> None:
        body = self.limits.model_dump_json().encode()
        self._reply(query, Outcome(200, body), "limits", time.perf_counter())

    def _on_health(self, query: zenoh.Query) -> None:
        """`health`; `health?ready` is `/readyz`'s answer, the store checked too (on a store
        thread: a ping may wait on the database)."""
        started = time.perf_counter()
        if "ready" not in query.parameters:
            self._answer_health(query, started, check_store=False)
        elif not self._backlog.acquire(blocking=False):
            self._reply(query, _busy(), "health", started)
        else:
            try:
                self._executor.submit(self._answer_health, query, started, check_store=True)
            except RuntimeError:  # shutting down
                self._backlog.release()
                query.drop()

    def _answer_health(self, query: zenoh.Query, started: float, *, check_store: bool) -> None:
        try:
            body = self.health(check_store=check_store).model_dump_json(exclude_none=True)
            self._reply(query, Outcome(200, body.encode()), "health", started)
        finally:
            if check_store:
                self._backlog.release()

    # -- skills ---------------------------------------------------------------------------------

    def _on_skills(self, query: zenoh.Query) -> None:
        started = time.perf_counter()
        size = len(query.payload) if query.payload is not None else 0
        refusal = self._too_large(size)
        if refusal is None and not self._backlog.acquire(blocking=False):
            refusal = _busy()
        if refusal is not None:
            self._reply(query, refusal, "skills", started)
            return
        try:
            self._executor.submit(self._skills_query, query, started)
        except RuntimeError:  # shutting down
            self._backlog.release()
            query.drop()

    def _skills_query(self, query: zenoh.Query, started: float) -> None:
        try:
            self._answer_skills_query(query, started)
        finally:
            self._backlog.release()

    def _answer_skills_query(self, query: zenoh.Query, started: float) -> None:
        key = str(query.key_expr)
        parts = key.split("/skills", 1)[1].strip("/").split("/") if "/skills" in key else []
        parts = [p for p in parts if p]
        payload = query.payload.to_bytes() if query.payload is not None else None
        route = "skills/" + "/".join(["{id}", *parts[1:2]]) if parts else "skills"
        try:
            outcome = self._skill_outcome(parts, payload, query.parameters)
        except OperationError as exc:
            outcome = outcome_for(exc)
        except Exception as exc:
            outcome = outcome_for(exc)
        self._reply(query, outcome, route, started)

    def _skill_outcome(self, parts: list[str], payload: bytes | None, params: Any) -> Outcome:
        skills = self.skills
        key = params.get("idempotency_key")
        if not parts:
            if payload:
                return skills.create(payload, key)
            return skills.list(
                _int(params, "offset", 0, 0, MAX_OFFSET), _int(params, "limit", 50, 1, 500)
            )
        skill_id, rest = parts[0], parts[1:]
        if not rest:
            return skills.get(skill_id)
        verb = rest[0]
        if verb == "delete" and len(rest) == 1:
            return skills.delete(skill_id)
        if verb == "reproduce" and len(rest) == 1:
            return skills.reproduce(skill_id, payload or b"{}", key)
        if verb == "demonstrations" and len(rest) == 1:
            return skills.add_demonstrations(skill_id, payload or b"")
        if verb == "reproductions" and len(rest) == 1:
            return skills.reproductions(
                skill_id,
                _int(params, "offset", 0, 0, MAX_OFFSET),
                _int(params, "limit", 20, 1, 100),
            )
        if verb == "reproductions" and len(rest) == 2:
            return skills.reproduction(skill_id, rest[1])
        return outcome_for(not_found("skill operation", "/".join(parts)))

    def _on_demonstrations(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        skill_id = key.split("/")[-2]
        refusal = self._too_large(len(sample.payload))
        if refusal is None and not self._backlog.acquire(blocking=False):
            refusal = _busy()
        if refusal is not None:
            self._refuse(skill_id, refusal)
            return
        payload = sample.payload.to_bytes()
        try:
            self._executor.submit(self._store_demonstrations, skill_id, payload)
        except RuntimeError:  # shutting down
            self._backlog.release()

    def _store_demonstrations(self, skill_id: str, payload: bytes) -> None:
        try:
            outcome = self.skills.add_demonstrations(skill_id, payload)
        finally:
            self._backlog.release()
        if outcome.ok:
            self.metrics.demonstrations.labels("stored").inc()
        else:
            self._refuse(skill_id, outcome)

    def _refuse(self, skill_id: str, outcome: Outcome) -> None:
        """Report a refused batch on `skills/<id>/refusals` (and count it)."""
        self.metrics.demonstrations.labels("refused").inc()
        log.warning("demonstrations for %s refused: %s", skill_id, outcome.body[:500].decode())
        with self._refusal_lock:
            self._refusal_seq += 1
            seq = self._refusal_seq
        try:
            message = DemonstrationsRefusal(
                stamp=time.time(),
                seq=seq,
                instance=self.instance,
                skill=skill_id,
                problem=ProblemDocument.model_validate_json(outcome.body),
            )
            assert self.session is not None
            self.session.put(
                f"{PREFIX}/skills/{skill_id}/refusals",
                message.model_dump_json(exclude_none=True),
                encoding=JSON,
            )
        except Exception:
            log.exception("could not report the refusal for %s", skill_id)


def _busy() -> Outcome:
    detail = f"{MAX_BACKLOG} skill requests are waiting (limit {MAX_BACKLOG})"
    return outcome_for(OperationError.make(503, OVERLOADED, "Overloaded", detail))


def _int(params: Any, name: str, default: int, low: int, high: int | None = None) -> int:
    raw = params.get(name)
    if raw is None or raw == "":
        return default
    try:
        value = int(raw)
    except ValueError:
        value = None
    if value is None or value < low or (high is not None and value > high):
        bound = f"{low}..{high}" if high is not None else f">= {low}"
        raise OperationError.make(
            422,
            INVALID,
            "Invalid input",
            f"parameter {name} must be an integer {bound}",
            [(("parameters", name), f"must be an integer {bound}, got {raw!r}")],
        )
    return value
