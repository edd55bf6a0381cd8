"""Table definitions (SQLAlchemy Core), portable between SQLite and PostgreSQL."""

from __future__ import annotations

from sqlalchemy import (
    Column,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    PrimaryKeyConstraint,
    String,
    Table,
    Text,
)

metadata = MetaData()

skills = Table(
    "springline_skills",
    metadata,
    Column("id", String(40), primary_key=True),
    Column("name", String(200), nullable=False),
    Column("description", Text, nullable=False, default=""),
    Column("dim", Integer, nullable=False),
    Column("defaults", Text, nullable=False),
    Column("created_at", Float, nullable=False),
)
Index("springline_skills_order", skills.c.created_at, skills.c.id)

demonstrations = Table(
    "springline_demonstrations",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column(
        "skill_id", String(40), ForeignKey("springline_skills.id", ondelete="CASCADE"), index=True
    ),
    Column("body", Text, nullable=False),
    Column("created_at", Float, nullable=False),
    # samples in `body` (the skill's total is bounded); added after the first release, so
    # null in rows stored before (`SkillStore` fills them in when it opens the store)
    Column("points", Integer, nullable=True),
)

reproductions = Table(
    "springline_reproductions",
    metadata,
    Column("id", String(40), primary_key=True),
    Column(
        "skill_id",
        String(40),
        ForeignKey("springline_skills.id", ondelete="CASCADE"),
        nullable=False,
        index=True,
    ),
    Column("request", Text, nullable=False),
    Column("result", Text, nullable=False),
    Column("created_at", Float, nullable=False),
)

idempotency = Table(
    "springline_idempotency",
    metadata,
    Column("scope", String(300), nullable=False),
    Column("key", String(200), nullable=False),
    Column("fingerprint", String(64), nullable=False),
    Column("status", Integer, nullable=False),
    Column("body", Text, nullable=False),
    Column("created_at", Float, nullable=False),
    PrimaryKeyConstraint("scope", "key"),
)
