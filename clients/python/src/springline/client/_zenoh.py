"""`ZenohClient`: the same calls as queries on `springline/v1/...`, plus robot status.

Replies are JSON; refusals arrive as `reply_err` carrying the problem document and raise the
same exceptions as over HTTP.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any, TypeVar

import zenoh

from springline.schemas import FamilyResult, Reproduction, SensitivityResult
from springline.schemas.service import (
    Health,
    Limits,
    ReproductionPage,
    Skill,
    SkillPage,
    SkillSummary,
    StoredReproduction,
)
from springline.schemas.topology import TopologyError, check_routers, resolve_mode, session_settings

from ._base import AUTO, BaseClient, Call, _demo
from ._exceptions import ConnectError, NoServiceError, RequestTimeout
from ._instances import Attempts, Rotation
from ._types import JSONLike

T = TypeVar("T")

PREFIX = "springline/v1"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7448"


def client_config(
    connect: list[str] | None = None,
    mode: str = "auto",
    listen: list[str] | None = None,
    config_file: str | None = None,
    connect_timeout: float | None = None,
) -> zenoh.Config:
    """The shared session defaults (`springline.schemas.topology`: explicit endpoints, gossip
    on, multicast off; mode auto: a client, as it only connects; a client waits
    `connect_timeout` s, default 10, for its endpoint), or a JSON5 file's config with the
    endpoints given put over it. TopologyError: a mode that cannot work."""
    connect = connect or [DEFAULT_ENDPOINT]
    if config_file is not None:
        cfg = zenoh.Config.from_file(config_file)
        if mode != "auto":
            cfg.insert_json5("mode", json.dumps(resolve_mode(mode, listen or [], connect)))
        cfg.insert_json5("connect/endpoints", json.dumps(connect))
        if listen is not None:
            cfg.insert_json5("listen/endpoints", json.dumps(listen))
        return cfg
    resolved = resolve_mode(mode, listen or [], connect)
    wait = {} if connect_timeout is None else {"connect_timeout_ms": int(connect_timeout * 1000)}
    cfg = zenoh.Config()
    for key, value in session_settings(resolved, listen or [], connect, **wait).items():
        cfg.insert_json5(key, json.dumps(value))
    return cfg


def _endpoints(cfg: zenoh.Config) -> list[str]:
    """The connect endpoints of `cfg` (a per-mode table counts as none)."""
    value = json.loads(cfg.get_json("connect/endpoints"))
    return [str(e) for e in value] if isinstance(value, list) else []


def _check_session(cfg: zenoh.Config, session: zenoh.Session) -> None:
    """Refuse (TopologyError) a peer session that reached a router."""
    connect = json.loads(cfg.get_json("connect/endpoints"))
    check_routers(
        json.loads(cfg.get_json("mode")) or "peer", list(session.info.routers_zid()), connect
    )


class Subscription:
    """A live subscription; `close()` (or leaving the `with` block) ends it."""

    def __init__(self, subscriber: Any) -> None:
        self._subscriber = subscriber

    def close(self) -> None:
        """Stop receiving."""
        self._subscriber.undeclare()

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ZenohClient(BaseClient):
    """Zenoh client: `with ZenohClient(["tcp/127.0.0.1:7448"]) as z: z.reproduce(problem)`.

    Parameters
    ----------
    connect : list of str
        Endpoints to connect to: a service's listen endpoint or a router's.
    mode : str
        `auto` (default: a client of what it connects to, a service or a router), `client`
        or `peer` (direct connections only: a peer that reaches a router raises
        `TopologyError`, a `ValueError`).
    instance : str, optional
        Send every call to this service instance's own keys. By default calls go round robin
        over the live instances (their liveliness tokens), each to the instance's own keys,
        and to the next instance when one goes away during a call (idempotent calls only,
        see `_instances.py`); with no instance known yet, to the shared keys.
    session : zenoh.Session, optional
        Reuse an open session (it is not closed by `close()`).
    connect_timeout : float, optional
        Seconds a client waits for its endpoint before `ConnectError` (default 10: a router
        or service starting late).
    """

    def __init__(
        self,
        connect: list[str] | None = None,
        *,
        mode: str = "auto",
        listen: list[str] | None = None,
        config_file: str | None = None,
        instance: str | None = None,
        session: zenoh.Session | None = None,
        timeout: float = 60.0,
        retries: int = 2,
        validate: bool = True,
        wait: float = 5.0,
        connect_timeout: float | None = None,
    ) -> None:
        super().__init__(timeout=timeout, retries=retries, validate=validate)
        self.instance = instance
        self.backoff = 0.1
        self._own = session is None
        self.endpoints: list[str] = []
        """Where this client's own session connects (empty for a session passed in)."""
        if session is None:
            cfg = client_config(connect, mode, listen, config_file, connect_timeout)
            self.endpoints = _endpoints(cfg)
            try:
                session = zenoh.open(cfg)
            except zenoh.ZError as exc:
                raise ConnectError(str(exc)) from exc
            try:
                _check_session(cfg, session)
            except TopologyError:
                session.close()
                raise
        self.session = session
        self.instances = Rotation([instance] if instance else [])
        self._alive: Any = None
        if instance is None:
            self._alive = session.liveliness().declare_subscriber(
                f"{PREFIX}/alive/service/*", self._on_alive, history=True
            )
        if wait > 0:
            self.wait_for_service(wait)

    def close(self) -> None:
        """Close the session (when this client opened it)."""
        if self._alive is not None:
            with contextlib.suppress(zenoh.ZError):
                self._alive.undeclare()
            self._alive = None
        if self._own:
            self.session.close()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        """A service's liveliness token appeared or went away (its process ended)."""
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        if sample.kind == zenoh.SampleKind.PUT:
            self.instances.add(name)
        else:
            self.instances.remove(name)

    def __enter__(self) -> ZenohClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- discovery --------------------------------------------------------------------------------

    def services(self, timeout: float = 2.0) -> list[str]:
        """Instance ids of the live services (their liveliness tokens), asked again until one
        answers or `timeout` passes: just after the session opens, through a router, the
        routes may not be there yet and a single ask comes back empty."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            out = self._alive_services(max(min(left, 0.5), 0.01))
            if out or time.monotonic() >= deadline:
                return out
            time.sleep(0.05)

    def _alive_services(self, timeout: float) -> list[str]:
        """One liveliness ask for the services' tokens."""
        out = []
        for reply in self.session.liveliness().get(f"{PREFIX}/alive/service/*", timeout=timeout):
            if reply.ok is not None:
                out.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
        return sorted(out)

    def wait_for_service(self, timeout: float = 5.0) -> bool:
        """Wait until at least one service (or `instance`) is alive; False on timeout."""
        deadline = time.monotonic() + timeout
        while True:
            alive = self._alive_services(0.5)
            if (self.instance in alive) if self.instance else alive:
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)

    # -- transport --------------------------------------------------------------------------------

    def _key(self, call: Call[Any], instance: str | None = None) -> str:
        instance = instance or self.instance
        base = f"{PREFIX}/instances/{instance}" if instance else PREFIX
        return f"{base}/{call.key}"

    def _query(self, call: Call[Any], instance: str | None = None) -> tuple[int, bytes] | None:
        """One query: (status, body) of the first reply, None when nobody answered."""
        key = self._key(call, instance)
        selector = zenoh.Selector(key, call.params) if call.params else key
        replies = self.session.get(
            selector,
            payload=call.body,
            encoding=zenoh.Encoding.APPLICATION_JSON if call.body is not None else None,
            timeout=self.timeout,
        )
        for reply in replies:
            if reply.ok is not None:
                return 200, reply.ok.payload.to_bytes()
            body = reply.err.payload.to_bytes()
            if str(reply.err.encoding).startswith("application/problem+json"):
                return _status(body), body
            raise RequestTimeout(body.decode(errors="replace") or "timed out")
        return None

    def _send(self, call: Call[T]) -> T:
        attempts = Attempts(
            self.instances, retries=self.retries, idempotent=call.idempotent, backoff=self.backoff
        )
        started, tried = time.monotonic(), []
        while True:
            # no instance known (yet): the shared keys, which any instance answers
            instance = None if attempts.empty else attempts.next()
            tried.append(self._key(call, instance))
            answer = self._query(call, instance)
            if answer is None:
                wait = attempts.after_failure(instance or "")
                if wait is None:
                    waited = time.monotonic() - started
                    raise NoServiceError(tried, self.endpoints, waited, self.timeout)
            else:
                wait = None
                if self._retryable_status(*answer):
                    wait = attempts.after_failure(instance or "", down=False)
                if wait is None:
                    if instance:
                        self.instances.answered(instance)
                    return self._answer(call, *answer)
            time.sleep(wait)

    # -- operations -------------------------------------------------------------------------------

    def reproduce(self, problem: JSONLike | None = None, **fields: Any) -> Reproduction:
        """Solve a Problem."""
        return self._send(self._reproduce(problem, fields))

    def sensitivity(self, request: JSONLike | None = None, **fields: Any) -> SensitivityResult:
        """Sweep one constraint's perturbation."""
        return self._send(self._sensitivity(request, fields))

    def family(self, request: JSONLike | None = None, **fields: Any) -> FamilyResult:
        """Reproductions at several obstacle confidence levels."""
        return self._send(self._family(request, fields))

    def limits(self) -> Limits:
        """The limits the service enforces."""
        return self._send(self._limits())

    def health(self) -> Health:
        """The answering service's health."""
        return self._send(self._health())

    def ready(self) -> Health:
        """The answering service's readiness, as `/readyz` answers it: `ready` also checks the
        store (the query `health?ready`)."""
        return self._send(replace(self._health(), params={"ready": "true"}))

    def create_skill(
        self,
        name: str,
        demonstrations: list[Any],
        defaults: JSONLike | None = None,
        *,
        description: str = "",
        idempotency_key: str | None = AUTO,
    ) -> Skill:
        """Store a skill."""
        return self._send(
            self._create_skill(name, demonstrations, defaults, description, idempotency_key)
        )

    def list_skills(self, offset: int = 0, limit: int = 50) -> SkillPage:
        """One page of skills, newest first."""
        return self._send(self._list_skills(offset, limit))

    def iter_skills(self, page_size: int = 100) -> Iterator[SkillSummary]:
        """Every skill, page by page."""
        offset: int | None = 0
        while offset is not None:
            page = self.list_skills(offset, page_size)
            yield from page.items
            offset = page.next_offset

    def get_skill(self, skill_id: str) -> Skill:
        """One skill with its demonstrations."""
        return self._send(self._get_skill(skill_id))

    def delete_skill(self, skill_id: str) -> None:
        """Delete a skill."""
        return self._send(self._delete_skill(skill_id))

    def add_demonstrations(self, skill_id: str, demonstrations: list[Any]) -> dict[str, Any]:
        """Append demonstrations and wait for the count."""
        return self._send(self._add_demonstrations(skill_id, demonstrations))

    def publish_demonstration(self, skill_id: str, demonstration: Any) -> None:
        """Publish a demonstration on `springline/v1/skills/<id>/demonstrations` (no answer)."""
        payload = json.dumps(_demo(demonstration)).encode()
        self.session.put(
            f"{PREFIX}/skills/{skill_id}/demonstrations",
            payload,
            encoding=zenoh.Encoding.APPLICATION_JSON,
        )

    def reproduce_skill(
        self,
        skill_id: str,
        parameters: JSONLike | None = None,
        *,
        idempotency_key: str | None = AUTO,
        **fields: Any,
    ) -> StoredReproduction:
        """Reproduce a skill and store the result."""
        return self._send(self._reproduce_skill(skill_id, parameters, fields, idempotency_key))

    def list_reproductions(
        self, skill_id: str, offset: int = 0, limit: int = 20
    ) -> ReproductionPage:
        """One page of a skill's reproductions."""
        return self._send(self._list_reproductions(skill_id, offset, limit))

    def get_reproduction(self, skill_id: str, reproduction_id: str) -> StoredReproduction:
        """One stored reproduction."""
        return self._send(self._get_reproduction(skill_id, reproduction_id))

    # -- robots -----------------------------------------------------------------------------------

    def subscribe_status(
        self, robot: str, callback: Callable[[dict[str, Any]], None]
    ) -> Subscription:
        """Call `callback(status)` for every status message of `robot` (on a zenoh thread)."""
        return self._subscribe(f"{PREFIX}/robots/{robot}/status", callback)

    def subscribe_joint_state(
        self, robot: str, callback: Callable[[dict[str, Any]], None]
    ) -> Subscription:
        """Call `callback(joint_state)` for every joint state of `robot`."""
        return self._subscribe(f"{PREFIX}/robots/{robot}/joint_state", callback)

    def _subscribe(self, key: str, callback: Callable[[dict[str, Any]], None]) -> Subscription:
        lock = threading.Lock()

        def handler(sample: zenoh.Sample) -> None:
            try:
                message = json.loads(sample.payload.to_bytes())
            except ValueError:
                return
            with lock:
                try:
                    callback(message)
                except Exception:  # a callback error must not kill the subscription
                    import logging

                    logging.getLogger("springline.client").exception("status callback failed")

        return Subscription(self.session.declare_subscriber(key, handler))


def _status(body: bytes) -> int:
    try:
        return int(json.loads(body).get("status", 500))
    except (ValueError, AttributeError, TypeError):
        return 500
