"""Skills, their demonstrations and reproductions, and idempotent writes, in one SQL store.

Every write is one transaction: a skill with all its demonstrations, or a reproduction with
its idempotency record, is stored entirely or not at all.
"""

from __future__ import annotations

import hashlib
import json
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Connection, Engine, delete, func, insert, inspect, select, update
from sqlalchemy.exc import IntegrityError, OperationalError, ProgrammingError

from springline.schemas import Demonstration
from springline.schemas.service import (
    ReproductionPage,
    Skill,
    SkillCreate,
    SkillPage,
    SkillSummary,
    StoredReproduction,
)

from .engine import is_sqlite, make_engine
from .tables import demonstrations, idempotency, metadata, reproductions, skills


class IdempotencyConflict(Exception):
    """The Idempotency-Key was used before with a different request."""


class SkillNotFound(KeyError):
    """No skill with this id."""


class SkillFull(Exception):
    """Adding these demonstrations would take the skill past a limit (nothing was added)."""

    def __init__(self, what: str, have: int, adding: int, most: int) -> None:
        self.what, self.have, self.adding, self.most = what, have, adding, most
        super().__init__(
            f"the skill holds {have} {what}; {adding} more would exceed the limit of {most}"
        )


@dataclass(frozen=True, slots=True)
class SkillParts:
    """What a reproduce needs of a skill, as stored: its defaults and each demonstration's
    JSON text (assembled into the Problem without being parsed)."""

    defaults: dict[str, Any]
    demonstrations: list[str]


@dataclass(frozen=True, slots=True)
class StoredResponse:
    """The response of an idempotent write: the first one for its key when `replayed`."""

    status: int
    body: bytes
    replayed: bool = False


def fingerprint(*parts: bytes | str) -> str:
    """A stable digest of a request, to tell a retry from a different request."""
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode() if isinstance(p, str) else p)
        h.update(b"\0")
    return h.hexdigest()


def new_id(prefix: str) -> str:
    """A fresh id that is also a valid zenoh key chunk."""
    return f"{prefix}{uuid.uuid4().hex}"


class SkillStore:
    """The store behind REST and zenoh (thread-safe; share one per process)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.engine: Engine = make_engine(url)
        self._create_tables()

    def _create_tables(self) -> None:
        for attempt in range(5):
            try:
                metadata.create_all(self.engine)
                self._migrate()
                return
            except (IntegrityError, ProgrammingError, OperationalError):
                if attempt == 4:  # another process may be creating the same tables
                    raise
                time.sleep(0.2 * (attempt + 1))

    def _migrate(self) -> None:
        """Bring a store made by an earlier release up to date: the demonstrations' `points`
        column, added and filled in (once; each stored demonstration parsed then)."""
        columns = {c["name"] for c in inspect(self.engine).get_columns(demonstrations.name)}
        with self._write() as conn, conn.begin():
            if "points" not in columns:
                conn.exec_driver_sql(f"ALTER TABLE {demonstrations.name} ADD COLUMN points INTEGER")
            rows = conn.execute(
                select(demonstrations.c.id, demonstrations.c.body).where(
                    demonstrations.c.points.is_(None)
                )
            ).all()
            for row in rows:
                n = len(json.loads(row.body)["points"])
                conn.execute(
                    update(demonstrations).where(demonstrations.c.id == row.id).values(points=n)
                )

    @property
    def backend(self) -> str:
        """`sqlite` or `postgresql`."""
        return self.engine.dialect.name

    def close(self) -> None:
        """Release every connection."""
        self.engine.dispose()

    def ping(self) -> bool:
        """True when the database answers."""
        try:
            with self.engine.connect() as conn:
                conn.execute(select(1))
            return True
        except Exception:
            return False

    def _write(self) -> Any:
        conn = self.engine.connect()
        if is_sqlite(self.engine):
            conn = conn.execution_options(write=True)
        return conn

    # -- idempotency ----------------------------------------------------------------------------

    def idempotent(
        self,
        scope: str,
        key: str | None,
        request_fingerprint: str,
        write: Callable[[Connection], tuple[int, bytes]],
    ) -> StoredResponse:
        """Run `write` in one transaction, once per (scope, key); a retry gets the first answer.

        Raises IdempotencyConflict when `key` was used with a different request.
        """
        if key is not None:
            earlier = self.replay(scope, key, request_fingerprint)
            if earlier is not None:
                return earlier
        try:
            with self._write() as conn, conn.begin():
                status, body = write(conn)
                if key is not None:
                    conn.execute(
                        insert(idempotency).values(
                            scope=scope,
                            key=key,
                            fingerprint=request_fingerprint,
                            status=status,
                            body=body.decode(),
                            created_at=time.time(),
                        )
                    )
        except IntegrityError:
            if key is None:
                raise
            earlier = self.replay(scope, key, request_fingerprint)
            if earlier is None:
                raise
            return earlier
        return StoredResponse(status, body)

    def replay(self, scope: str, key: str, request_fingerprint: str) -> StoredResponse | None:
        """The stored response for (scope, key), or None; conflict on a different request."""
        with self.engine.connect() as conn:
            row = conn.execute(
                select(idempotency.c.fingerprint, idempotency.c.status, idempotency.c.body).where(
                    idempotency.c.scope == scope, idempotency.c.key == key
                )
            ).first()
        if row is None:
            return None
        if row.fingerprint != request_fingerprint:
            raise IdempotencyConflict(key)
        return StoredResponse(row.status, row.body.encode(), replayed=True)

    # -- skills -----------------------------------------------------------------------------------

    def insert_skill(self, conn: Connection, create: SkillCreate) -> Skill:
        """Insert a skill with its demonstrations inside the caller's transaction."""
        now = time.time()
        skill_id = new_id("sk")
        defaults = create.defaults.set_fields()
        conn.execute(
            insert(skills).values(
                id=skill_id,
                name=create.name,
                description=create.description,
                dim=create.demonstrations[0].dim,
                defaults=json.dumps(defaults),
                created_at=now,
            )
        )
        conn.execute(
            insert(demonstrations),
            [
                {
                    "skill_id": skill_id,
                    "body": d.model_dump_json(exclude_none=True),
                    "created_at": now,
                    "points": len(d.points),
                }
                for d in create.demonstrations
            ],
        )
        return Skill(
            id=skill_id,
            name=create.name,
            description=create.description,
            dim=create.demonstrations[0].dim,
            demonstrations=list(create.demonstrations),
            defaults=defaults,
            reproductions=0,
            created_at=now,
        )

    def insert_prepared_skill(
        self, conn: Connection, header: dict[str, Any], texts: list[str]
    ) -> bytes:
        """Insert a skill validated by a worker (`app.skill_docs.Prepared`: its header and
        each demonstration's canonical JSON) inside the caller's transaction; the Skill JSON,
        assembled without parsing the demonstrations."""
        now = time.time()
        skill_id = new_id("sk")
        conn.execute(
            insert(skills).values(
                id=skill_id,
                name=header["name"],
                description=header["description"],
                dim=header["dim"],
                defaults=json.dumps(header["defaults"]),
                created_at=now,
            )
        )
        conn.execute(
            insert(demonstrations),
            [
                {"skill_id": skill_id, "body": t, "created_at": now, "points": n}
                for t, n in zip(texts, header["points"], strict=True)
            ],
        )
        return _skill_json(
            skill_id,
            header["name"],
            header["description"],
            header["dim"],
            texts,
            json.dumps(header["defaults"]),
            0,
            now,
        )

    def create_skill(self, create: SkillCreate) -> Skill:
        """Store a new skill (not idempotent; see `idempotent`)."""
        with self._write() as conn, conn.begin():
            return self.insert_skill(conn, create)

    def get_skill(self, skill_id: str) -> Skill:
        """A skill with every demonstration; raises SkillNotFound."""
        with self.engine.connect() as conn, conn.begin():
            row = conn.execute(select(skills).where(skills.c.id == skill_id)).first()
            if row is None:
                raise SkillNotFound(skill_id)
            demos = conn.execute(
                select(demonstrations.c.body)
                .where(demonstrations.c.skill_id == skill_id)
                .order_by(demonstrations.c.id)
            ).scalars()
            demo_list = [Demonstration.model_validate_json(b) for b in demos]
            count = conn.execute(
                select(func.count()).where(reproductions.c.skill_id == skill_id)
            ).scalar_one()
        return Skill(
            id=row.id,
            name=row.name,
            description=row.description,
            dim=row.dim,
            demonstrations=demo_list,
            defaults=json.loads(row.defaults),
            reproductions=count,
            created_at=row.created_at,
        )

    def get_skill_json(self, skill_id: str) -> bytes:
        """A skill's JSON (as `get_skill`, field for field), assembled from the stored text
        without parsing a demonstration; raises SkillNotFound."""
        with self.engine.connect() as conn, conn.begin():
            row = conn.execute(select(skills).where(skills.c.id == skill_id)).first()
            if row is None:
                raise SkillNotFound(skill_id)
            demos = list(
                conn.execute(
                    select(demonstrations.c.body)
                    .where(demonstrations.c.skill_id == skill_id)
                    .order_by(demonstrations.c.id)
                ).scalars()
            )
            count = conn.execute(
                select(func.count()).where(reproductions.c.skill_id == skill_id)
            ).scalar_one()
        return _skill_json(
            row.id, row.name, row.description, row.dim, demos, row.defaults, count, row.created_at
        )

    def skill_parts(self, skill_id: str) -> SkillParts:
        """The defaults and demonstration texts of a skill; raises SkillNotFound."""
        with self.engine.connect() as conn, conn.begin():
            defaults = conn.execute(
                select(skills.c.defaults).where(skills.c.id == skill_id)
            ).scalar()
            if defaults is None:
                raise SkillNotFound(skill_id)
            demos = conn.execute(
                select(demonstrations.c.body)
                .where(demonstrations.c.skill_id == skill_id)
                .order_by(demonstrations.c.id)
            ).scalars()
            return SkillParts(json.loads(defaults), list(demos))

    def list_skills(self, offset: int = 0, limit: int = 50) -> SkillPage:
        """One page of skills, newest first."""
        demo_count = (
            select(func.count())
            .where(demonstrations.c.skill_id == skills.c.id)
            .scalar_subquery()
            .label("n_demos")
        )
        repro_count = (
            select(func.count())
            .where(reproductions.c.skill_id == skills.c.id)
            .scalar_subquery()
            .label("n_repros")
        )
        with self.engine.connect() as conn, conn.begin():
            total = conn.execute(select(func.count()).select_from(skills)).scalar_one()
            rows = conn.execute(
                select(skills, demo_count, repro_count)
                .order_by(skills.c.created_at.desc(), skills.c.id.desc())
                .offset(offset)
                .limit(limit)
            ).all()
        items = [
            SkillSummary(
                id=r.id,
                name=r.name,
                description=r.description,
                dim=r.dim,
                demonstrations=r.n_demos,
                reproductions=r.n_repros,
                created_at=r.created_at,
            )
            for r in rows
        ]
        nxt = offset + len(items) if offset + len(items) < total else None
        return SkillPage(items=items, total=total, offset=offset, limit=limit, next_offset=nxt)

    def delete_skill(self, skill_id: str) -> bool:
        """Delete a skill with its demonstrations, reproductions and the idempotency records
        that answer with it (a create retried after the delete creates anew, rather than
        answering 201 with the deleted id); False when absent."""
        with self._write() as conn, conn.begin():
            conn.execute(
                delete(idempotency).where(
                    (idempotency.c.scope == f"skills.reproduce:{skill_id}")
                    | (
                        (idempotency.c.scope == "skills.create")
                        & idempotency.c.body.startswith(f'{{"id":"{skill_id}",', autoescape=True)
                    )
                )
            )
            conn.execute(delete(reproductions).where(reproductions.c.skill_id == skill_id))
            conn.execute(delete(demonstrations).where(demonstrations.c.skill_id == skill_id))
            gone = conn.execute(delete(skills).where(skills.c.id == skill_id)).rowcount
        return gone > 0

    def add_demonstrations(self, skill_id: str, demos: list[Demonstration]) -> int:
        """Append demonstrations to a skill (all or none); the skill's new count.

        Raises SkillNotFound, or ValueError when a demonstration has the wrong dimension.
        """
        dims = {d.dim for d in demos}
        if len(dims) > 1:
            raise ValueError(f"the demonstrations mix {sorted(dims)} dimensions")
        return self.add_prepared_demonstrations(
            skill_id,
            demos[0].dim if demos else 0,
            [d.model_dump_json(exclude_none=True) for d in demos],
            [len(d.points) for d in demos],
        )

    def add_prepared_demonstrations(
        self,
        skill_id: str,
        dim: int,
        bodies: list[str],
        points: list[int],
        *,
        max_demonstrations: int | None = None,
        max_points: int | None = None,
    ) -> int:
        """Append demonstrations of `dim` dimensions, given as canonical JSON with their
        sample counts (all or none); the skill's new count. The skill's totals, this batch
        included, stay within `max_demonstrations` and `max_points` (checked under the
        skill's row lock, so concurrent batches cannot pass a limit together).

        Raises SkillNotFound, ValueError (wrong dimension) or SkillFull.
        """
        if not bodies:
            raise ValueError("needs at least one demonstration")
        with self._write() as conn, conn.begin():
            skill_dim = conn.execute(
                select(skills.c.dim).where(skills.c.id == skill_id).with_for_update()
            ).scalar()
            if skill_dim is None:
                raise SkillNotFound(skill_id)
            if dim != skill_dim:
                raise ValueError(f"the demonstrations have {dim} dimensions, the skill {skill_dim}")
            have, have_points = conn.execute(
                select(func.count(), func.coalesce(func.sum(demonstrations.c.points), 0)).where(
                    demonstrations.c.skill_id == skill_id
                )
            ).one()
            if max_demonstrations is not None and have + len(bodies) > max_demonstrations:
                raise SkillFull("demonstrations", have, len(bodies), max_demonstrations)
            if max_points is not None and have_points + sum(points) > max_points:
                raise SkillFull("points", have_points, sum(points), max_points)
            now = time.time()
            conn.execute(
                insert(demonstrations),
                [
                    {"skill_id": skill_id, "body": b, "created_at": now, "points": n}
                    for b, n in zip(bodies, points, strict=True)
                ],
            )
            return have + len(bodies)

    # -- reproductions ----------------------------------------------------------------------------

    def insert_reproduction(
        self, conn: Connection, skill_id: str, request: dict[str, Any], result_json: bytes
    ) -> bytes:
        """Store a reproduction inside the caller's transaction; the StoredReproduction JSON."""
        exists = conn.execute(select(skills.c.id).where(skills.c.id == skill_id)).scalar()
        if exists is None:
            raise SkillNotFound(skill_id)
        rid = new_id("rp")
        now = time.time()
        request_json = json.dumps(request, separators=(",", ":"))
        conn.execute(
            insert(reproductions).values(
                id=rid,
                skill_id=skill_id,
                request=request_json,
                result=result_json.decode(),
                created_at=now,
            )
        )
        return _stored_json(rid, skill_id, now, request_json, result_json.decode())

    def get_reproduction(self, skill_id: str, reproduction_id: str) -> bytes:
        """One stored reproduction's JSON; raises SkillNotFound (for either id)."""
        with self.engine.connect() as conn:
            row = conn.execute(
                select(reproductions).where(
                    reproductions.c.id == reproduction_id, reproductions.c.skill_id == skill_id
                )
            ).first()
        if row is None:
            raise SkillNotFound(reproduction_id)
        return _stored_json(row.id, row.skill_id, row.created_at, row.request, row.result)

    def list_reproductions(
        self, skill_id: str, offset: int = 0, limit: int = 20
    ) -> ReproductionPage:
        """One page of a skill's reproductions, newest first; raises SkillNotFound."""
        with self.engine.connect() as conn, conn.begin():
            if conn.execute(select(skills.c.id).where(skills.c.id == skill_id)).scalar() is None:
                raise SkillNotFound(skill_id)
            total = conn.execute(
                select(func.count()).where(reproductions.c.skill_id == skill_id)
            ).scalar_one()
            rows = conn.execute(
                select(reproductions)
                .where(reproductions.c.skill_id == skill_id)
                .order_by(reproductions.c.created_at.desc(), reproductions.c.id.desc())
                .offset(offset)
                .limit(limit)
            ).all()
        items = [
            StoredReproduction.model_validate_json(
                _stored_json(r.id, r.skill_id, r.created_at, r.request, r.result)
            )
            for r in rows
        ]
        nxt = offset + len(items) if offset + len(items) < total else None
        return ReproductionPage(
            items=items, total=total, offset=offset, limit=limit, next_offset=nxt
        )


def _skill_json(
    skill_id: str,
    name: str,
    description: str,
    dim: int,
    demos: list[str],
    defaults: str,
    reproductions: int,
    created: float,
) -> bytes:
    """Skill JSON assembled from stored JSON text (the demonstrations are not re-encoded as
    JSON): each demonstration encoded on its own, then one join, so that no single call
    copies the whole document more than once (each such copy holds the GIL)."""
    head = json.dumps(
        {"id": skill_id, "name": name, "description": description, "dim": dim},
        separators=(",", ":"),
    )[:-1]
    tail = json.dumps(
        {"reproductions": reproductions, "created_at": created}, separators=(",", ":")
    )
    parts = [f'{head},"demonstrations":['.encode()]
    for i, demo in enumerate(demos):
        if i:
            parts.append(b",")
        parts.append(demo.encode())
    parts.append(f'],"defaults":{defaults},{tail[1:]}'.encode())
    return b"".join(parts)


def _stored_json(rid: str, skill_id: str, created: float, request: str, result: str) -> bytes:
    """StoredReproduction JSON assembled from stored JSON text (no re-encoding of the result)."""
    head = json.dumps(
        {"id": rid, "skill_id": skill_id, "created_at": created}, separators=(",", ":")
    )[:-1]
    return f'{head},"request":{request},"result":{result}}}'.encode()
