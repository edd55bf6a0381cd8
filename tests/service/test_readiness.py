"""Readiness is honest and the zenoh front end answers from the moment it is reported."""

from __future__ import annotations

import httpx
from service_support import ServiceProcess, sample_problem

import springline.client as sdk


def test_zenoh_answers_as_soon_as_ready() -> None:
    """`ServiceProcess.start` returns at the first 200 from /readyz: a zenoh client opened
    right then finds the service and has its query solved; the health says how many
    workers are warm."""
    with ServiceProcess(workers=2, every_worker=False) as svc:
        with sdk.ZenohClient([svc.zenoh_endpoint], retries=0) as z:
            result = z.reproduce(sample_problem(20))
            state = z.health()
        assert len(result.reproduction) == 20
        assert state.ready and state.zenoh
        assert state.pool is not None and 1 <= (state.pool.up or 0) <= 2
        ready = httpx.get(svc.url + "/readyz").json()
        assert ready["ready"] and ready["store"] == "sqlite"


def test_the_front_end_does_not_import_the_engine() -> None:
    """The service process imports its web, store and zenoh stacks only; the engine (numpy,
    scipy) loads in the fork server and the workers, side by side with the front end."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from springline.service.http import create_app\n"
        "from springline.service.runtime import Runtime\n"
        "import springline.service.zenoh_front, springline.service.__main__\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'scipy')"
        " or m.startswith('springline.engine')))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
