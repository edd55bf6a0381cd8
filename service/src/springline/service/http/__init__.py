"""The REST front end: a FastAPI app over the application layer (`create_app`)."""

from .app import create_app

__all__ = ["create_app"]
