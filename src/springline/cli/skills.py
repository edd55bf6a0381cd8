"""CLI commands: `springline skills create|list|get|delete|reproduce`, the skill store of a
running service over HTTP (`--url`, repeatable) or zenoh (`--zenoh`, `--connect`).

Results are JSON on standard output; a refusal is the service's problem document on standard
error with the exit codes of `springline.schemas.errors` (2 invalid, 3 infeasible, 4 timeout,
1 other, e.g. not found), and no answer at all exits 9.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from .service_client import (
    DEFAULT_MODE,
    ConnectOpt,
    ModeOpt,
    TimeoutOpt,
    TokenOpt,
    UrlOpt,
    ZenohOpt,
    call,
    emit,
    target,
)

app = typer.Typer(
    name="skills",
    help="Create, list, show, delete and reproduce the skills of a running service.",
    no_args_is_help=True,
    rich_markup_mode=None,
)

SkillId = Annotated[
    str, typer.Argument(metavar="SKILL_ID", help="The skill's id (sk...).", show_default=False)
]
KeyOpt = Annotated[
    str | None,
    typer.Option(
        "--idempotency-key",
        metavar="KEY",
        help="Send this key: the same command again stores once (default: a fresh key).",
        show_default=False,
    ),
]


def register(root: typer.Typer) -> None:
    """Add the `skills` group to the root app."""
    root.add_typer(app)


def _read_json(source: str, what: str) -> Any:
    """JSON from a file or `-` (standard input); unreadable or invalid exits 2 with a problem
    document naming the file."""
    try:
        text = sys.stdin.read() if source == "-" else Path(source).read_text()
        return json.loads(text)
    except (OSError, ValueError) as exc:
        from springline.schemas.errors import EXIT_INVALID, problem_document

        detail = f"cannot read {what} from {source}: {getattr(exc, 'strerror', None) or exc}"
        doc = problem_document("invalid-input", detail, [what])
        typer.echo(doc.model_dump_json(exclude_none=True, indent=2), err=True)
        raise typer.Exit(EXIT_INVALID) from None


def _key(given: str | None) -> str:
    from springline.client import AUTO

    return AUTO if given is None else given


@app.command()
def create(
    file: Annotated[
        str,
        typer.Argument(
            metavar="FILE",
            help="JSON SkillCreate (name, demonstrations, defaults, description), or - for "
            "standard input; a bare list is taken as the demonstrations.",
        ),
    ],
    name: Annotated[
        str | None,
        typer.Option(metavar="NAME", help="The skill's name (overrides the file's)."),
    ] = None,
    description: Annotated[
        str | None, typer.Option(metavar="TEXT", help="Its description.")
    ] = None,
    idempotency_key: KeyOpt = None,
    url: UrlOpt = None,
    zenoh: ZenohOpt = False,
    connect: ConnectOpt = None,
    mode: ModeOpt = DEFAULT_MODE,
    token: TokenOpt = None,
    timeout: TimeoutOpt = 30.0,
) -> None:
    """Store a skill; prints it (with its id)."""
    data = _read_json(file, "skill")
    if not isinstance(data, dict):  # a bare list of demonstrations
        data = {"demonstrations": data}
    skill_name = name if name is not None else data.get("name", "")
    where = target(url, zenoh, connect, mode, token, timeout)
    skill = call(
        where,
        lambda c: c.create_skill(
            skill_name,
            data.get("demonstrations") or [],
            data.get("defaults"),
            description=description if description is not None else data.get("description", ""),
            idempotency_key=_key(idempotency_key),
        ),
    )
    emit(skill)


@app.command("list")
def list_(
    offset: Annotated[
        int, typer.Option(min=0, metavar="N", help="Skip this many (newest first).")
    ] = 0,
    limit: Annotated[int, typer.Option(min=1, max=500, metavar="N", help="Page size.")] = 50,
    every: Annotated[bool, typer.Option("--all", help="Every skill, page after page.")] = False,
    url: UrlOpt = None,
    zenoh: ZenohOpt = False,
    connect: ConnectOpt = None,
    mode: ModeOpt = DEFAULT_MODE,
    token: TokenOpt = None,
    timeout: TimeoutOpt = 30.0,
) -> None:
    """One page of skills (a SkillPage), or with --all the list of every skill."""
    where = target(url, zenoh, connect, mode, token, timeout)
    if every:
        emit(call(where, lambda c: list(c.iter_skills(limit))))
    else:
        emit(call(where, lambda c: c.list_skills(offset, limit)))


@app.command()
def get(
    skill_id: SkillId,
    url: UrlOpt = None,
    zenoh: ZenohOpt = False,
    connect: ConnectOpt = None,
    mode: ModeOpt = DEFAULT_MODE,
    token: TokenOpt = None,
    timeout: TimeoutOpt = 30.0,
) -> None:
    """One skill with its demonstrations and defaults."""
    where = target(url, zenoh, connect, mode, token, timeout)
    emit(call(where, lambda c: c.get_skill(skill_id)))


@app.command()
def delete(
    skill_id: SkillId,
    url: UrlOpt = None,
    zenoh: ZenohOpt = False,
    connect: ConnectOpt = None,
    mode: ModeOpt = DEFAULT_MODE,
    token: TokenOpt = None,
    timeout: TimeoutOpt = 30.0,
) -> None:
    """Delete a skill with its demonstrations and reproductions."""
    where = target(url, zenoh, connect, mode, token, timeout)
    call(where, lambda c: c.delete_skill(skill_id))
    emit({"deleted": skill_id})


@app.command()
def reproduce(
    skill_id: SkillId,
    file: Annotated[
        str | None,
        typer.Argument(
            metavar="FILE",
            help="JSON ProblemParameters overriding the skill's defaults (constraints, "
            "obstacles, ...), or - for standard input; none: the defaults.",
            show_default=False,
        ),
    ] = None,
    idempotency_key: KeyOpt = None,
    url: UrlOpt = None,
    zenoh: ZenohOpt = False,
    connect: ConnectOpt = None,
    mode: ModeOpt = DEFAULT_MODE,
    token: TokenOpt = None,
    timeout: TimeoutOpt = 60.0,
) -> None:
    """Reproduce a skill and store the result; prints the StoredReproduction."""
    parameters = _read_json(file, "parameters") if file is not None else None
    where = target(url, zenoh, connect, mode, token, timeout)
    emit(
        call(
            where,
            lambda c: c.reproduce_skill(
                skill_id, parameters, idempotency_key=_key(idempotency_key)
            ),
        )
    )
