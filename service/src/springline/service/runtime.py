"""Everything one service process runs: the solver pool, the store, the zenoh front end, metrics."""

from __future__ import annotations

import logging
import sys
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING

from springline.schemas.service import Health

from .app.skills import SkillService
from .memory import Activity, HeapTrimmer, keep_heap_warm
from .metrics import Metrics
from .pool import SolverPool
from .settings import Settings
from .startup import store_error, zenoh_error
from .store import SkillStore

if TYPE_CHECKING:
    from .zenoh_front import ZenohFrontEnd

log = logging.getLogger("springline.service")


def _version() -> str:
    try:
        return version("springline-service")
    except PackageNotFoundError:  # pragma: no cover - not installed
        return "0"


class Runtime:
    """The parts of a running service, started and stopped together."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.limits = settings.limits()
        self.metrics = Metrics()
        self.activity = Activity()  # large requests in flight, for the heap trimmer
        self.trimmer = HeapTrimmer(self.activity)
        self.pool = SolverPool(
            settings.workers,
            self.limits,
            max_queue=settings.max_queue,
            grace=settings.kill_grace,
            nice=settings.worker_nice,
            max_rss=settings.worker_max_rss,
            max_growth=settings.worker_max_growth,
            on_solve=self.metrics.observe_solve,
            activity=self.activity,
        )
        self.store: SkillStore | None = None
        self.skills: SkillService | None = None
        self.zenoh: ZenohFrontEnd | None = None
        self.version = _version()
        self.started = False

    def start(self) -> Runtime:
        """Start the pool (its workers come up in the background), open the store and the
        zenoh session; once only. A store or zenoh that cannot start raises `StartupError`
        (everything started so far stopped again)."""
        if self.started:
            return self
        self.started = True
        # large documents are copied into warm heap pages, handed back once the process is
        # quiet (memory.py)
        keep_heap_warm()
        self.trimmer.start()
        # the event loop waits no longer than this for the GIL while a store or feeder
        # thread copies a large document (Python's default: 5 ms)
        sys.setswitchinterval(0.001)
        self.pool.start()
        self.metrics.track_pool(self.pool)
        try:
            self._open()
        except BaseException:
            self.close()
            raise
        return self

    def _open(self) -> None:
        """The store, then the zenoh front end."""
        try:
            self.store = SkillStore(self.settings.store)
        except Exception as exc:
            raise store_error(self.settings.store, exc) from exc
        self.skills = skills = SkillService(self.store, self.pool.run, self.limits, self.activity)
        if self.settings.zenoh:
            from .zenoh_front import ZenohFrontEnd  # zenoh loads only when it is on

            front = ZenohFrontEnd(
                self.settings,
                pool=self.pool,
                skills=skills,
                metrics=self.metrics,
                health=self.health,
            )
            try:
                self.zenoh = front.start()
            except Exception as exc:
                front.close()
                raise zenoh_error(exc, self.settings.zenoh_config) from exc

    def close(self) -> None:
        """Stop everything (zenoh first, so no new query arrives)."""
        if self.zenoh is not None:
            self.zenoh.close()
            self.zenoh = None
        self.pool.close()
        if self.store is not None:
            self.store.close()
        self.trimmer.close()

    def health(self, *, check_store: bool = False) -> Health:
        """The process's health; `ready` needs a warm worker, the zenoh front end when it is on
        (and the store, when checked): from then on solves are answered at once, over HTTP
        and zenoh; `pool.up` says how many workers are warm."""
        ready = self.pool.serving and (self.zenoh is not None or not self.settings.zenoh)
        store_ok = None
        if check_store and self.store is not None:
            store_ok = self.store.ping()
            ready = ready and store_ok
        return Health(
            status="ok" if ready else "starting",
            ready=ready,
            instance=self.settings.instance,
            version=self.version,
            pool=self.pool.status(),
            store=None if self.store is None else self.store.backend,
            zenoh=self.zenoh is not None if self.settings.zenoh else None,
        )
