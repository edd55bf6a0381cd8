"""Spreading calls over several service instances: round robin over the live ones, failover.

`Rotation` holds the instances (HTTP base URLs or zenoh instance ids) and which of them failed
lately; each call takes its `Attempts`, which say where to send the next try and whether one
more try is safe:

- nothing was sent (the connection was refused, the instance is gone): the next instance,
  any call, no wait; once every instance has been tried it counts as a retry;
- the request may have arrived (the connection broke, no answer, a 502/503/504 that is not a
  solver timeout): retried, on the next instance after a backoff, only when the call is
  idempotent (reads, solves, and writes that carry an Idempotency-Key).
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Sequence


class Rotation:
    """Instances in round-robin order; one that failed is skipped for `cooldown` seconds."""

    def __init__(self, members: Sequence[str] = (), cooldown: float = 2.0) -> None:
        self.cooldown = cooldown
        self._lock = threading.Lock()
        self._members: list[str] = list(dict.fromkeys(members))
        self._down: dict[str, float] = {}
        self._turn = itertools.count()

    @property
    def members(self) -> list[str]:
        """Every instance, in the order given."""
        with self._lock:
            return list(self._members)

    def replace(self, members: Sequence[str]) -> None:
        """Set the instances (zenoh: the live ones, as liveliness reports them)."""
        with self._lock:
            self._members = list(dict.fromkeys(members))
            self._down = {m: t for m, t in self._down.items() if m in self._members}

    def add(self, member: str) -> None:
        """An instance came up."""
        with self._lock:
            if member not in self._members:
                self._members.append(member)
            self._down.pop(member, None)

    def remove(self, member: str) -> None:
        """An instance went away."""
        with self._lock:
            if member in self._members:
                self._members.remove(member)
            self._down.pop(member, None)

    def order(self) -> list[str]:
        """Every instance, starting at the next turn: the live ones first, then the ones that
        failed lately (the least recently failed first: it may be back)."""
        now = time.monotonic()
        with self._lock:
            members = self._members
            if not members:
                return []
            start = next(self._turn) % len(members)
            turned = members[start:] + members[:start]
            live = [m for m in turned if self._down.get(m, 0.0) <= now]
            failed = sorted((m for m in turned if m not in live), key=self._down.__getitem__)
            return live + failed

    def failed(self, member: str) -> None:
        """`member` did not answer: skip it for a while."""
        with self._lock:
            if member in self._members:
                self._down[member] = time.monotonic() + self.cooldown

    def answered(self, member: str) -> None:
        """`member` answered: it is live."""
        with self._lock:
            self._down.pop(member, None)


class Attempts:
    """Where one call goes, try after try (see the module's docstring)."""

    def __init__(
        self, rotation: Rotation, *, retries: int, idempotent: bool, backoff: float
    ) -> None:
        self.rotation = rotation
        self.retries = retries
        self.idempotent = idempotent
        self.backoff = backoff
        self._retried = 0
        self._round: list[str] = rotation.order()

    @property
    def empty(self) -> bool:
        """No instance to send to (a finished round starts the next one)."""
        if not self._round:
            self._round = self.rotation.order()
        return not self._round

    def next(self) -> str:
        """The instance for the next try (a new round, after a retry, starts over every
        instance, live ones first)."""
        if not self._round:
            self._round = self.rotation.order()
        return self._round.pop(0)

    def after_unsent(self, member: str) -> float | None:
        """The wait before the next try after a try that sent nothing; None: give up."""
        self.rotation.failed(member)
        if self._round:
            return 0.0
        return self._retry() if self.idempotent else None

    def after_failure(self, member: str, *, down: bool = True) -> float | None:
        """The wait before the next try after a try whose request may have arrived (`down`:
        the instance itself failed, not just this request)."""
        if down:
            self.rotation.failed(member)
        if not self.idempotent:
            return None
        if self._round:
            return 0.0
        return self._retry()

    def _retry(self) -> float | None:
        if self._retried >= self.retries:
            return None
        delay = self.backoff * (2**self._retried)
        self._retried += 1
        return delay
