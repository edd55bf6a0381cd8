"""`python -m springline.service`: serve with settings from the environment (SPRINGLINE_*)."""

from __future__ import annotations

import logging
import sys

import uvicorn

from .http import create_app
from .runtime import Runtime
from .settings import Settings
from .startup import StartupError, bind_http


def main(settings: Settings | None = None) -> None:
    """Run the service until interrupted (settings from the environment by default).

    The HTTP socket, the store and zenoh come up before uvicorn starts, so each start-up
    failure raises one `StartupError` (the caller prints it and exits with its code).
    """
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
    )
    try:
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        runtime.close()  # the lifespan closed it already, unless uvicorn never started it


if __name__ == "__main__":
    try:
        main()
    except StartupError as exc:
        sys.stderr.write(f"springline.service: {exc}\n")
        sys.exit(exc.code)
