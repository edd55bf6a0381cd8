"""`python -m springline.service`: serve with settings from the environment (SPRINGLINE_*)."""

from __future__ import annotations

import logging

import uvicorn

from .http import create_app
from .http.protocol import protocol_class
from .settings import Settings


def main(settings: Settings | None = None) -> None:
    """Run the service until interrupted (settings from the environment by default)."""
    settings = settings if settings is not None else Settings()
    logging.basicConfig(
        level=settings.log_level.upper(), format="%(levelname)s %(name)s: %(message)s"
    )
    uvicorn.run(
        create_app(settings),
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


if __name__ == "__main__":
    main()
