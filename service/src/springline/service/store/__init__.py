"""The skill store: SQLite (WAL) by default, PostgreSQL by DSN, through the same SQLAlchemy code."""

from .store import IdempotencyConflict, SkillStore, StoredResponse

__all__ = ["IdempotencyConflict", "SkillStore", "StoredResponse"]
