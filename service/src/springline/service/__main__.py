"""`python -m springline.service`: serve with settings from the environment (SPRINGLINE_*)."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from . import forkserver, memory

if TYPE_CHECKING:
    from .settings import Settings


def main(settings: Settings | None = None) -> None:
    """Run the service until interrupted (settings from the environment by default).

    The fork server starts first, importing the engine while this process imports its web,
    store and zenoh stacks. The HTTP socket, the store and zenoh come up before uvicorn
    starts, so each start-up failure raises one `StartupError` (the caller prints it and
    exits with its code).
    """
    memory.keep_heap_warm()  # before any thread starts (a thread's arena is set for good)
    forkserver.start()
    import logging

    import uvicorn

    from .http import create_app
    from .http.protocol import protocol_class
    from .runtime import Runtime
    from .settings import Settings
    from .startup import bind_http

    settings = settings if settings is not None else Settings()
    logging.basicConfig(
        level=settings.log_level.upper(), format="%(levelname)s %(name)s: %(message)s"
    )
    sock = bind_http(settings.host, settings.port)
    try:
        runtime = Runtime(settings).start()
    except BaseException:
        sock.close()
        raise
    config = uvicorn.Config(
        create_app(settings, runtime),
        host=settings.host,
        port=settings.port,
        log_level=settings.log_level,
        access_log=False,
        timeout_graceful_shutdown=10,
        # connection limits (docs/service.md, "Limits"): idle and slow clients are cut off
        http=protocol_class(settings.timeout_headers),
        timeout_keep_alive=settings.timeout_keep_alive,  # type: ignore[arg-type]
        limit_concurrency=settings.limit_concurrency,
        h11_max_incomplete_event_size=64 * 1024,
    )
    host, port = sock.getsockname()[:2]
    logging.getLogger("springline.service").info(
        "HTTP on http://%s:%d", f"[{host}]" if ":" in host else host, port
    )
    try:
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        runtime.close()  # the lifespan closed it already, unless uvicorn never started it


if __name__ == "__main__":
    from .startup import StartupError

    try:
        main()
    except StartupError as exc:
        sys.stderr.write(f"springline.service: {exc}\n")
        sys.exit(exc.code)
