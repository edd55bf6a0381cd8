"""`python -m springline.service`: serve with settings from the environment (SPRINGLINE_*)."""

from __future__ import annotations

import logging

import uvicorn

from .http import create_app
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
    )


if __name__ == "__main__":
    main()
