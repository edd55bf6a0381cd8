"""CLI commands of the engine: solve, sensitivity, family, plot, quickstart.

Each reads one JSON request from a file or standard input, writes the result JSON to
standard output and, on refusal, the problem document to standard error with exit code
2 (invalid input), 3 (infeasible), 4 (time limit), 5 (ill-conditioned) or 1 (any other)
(`springline.schemas.errors.exit_code`); never a traceback.

Nothing heavy at module level: the schemas, the service's application layer and the engine
are imported when a command runs (`springline --help` imports none of them).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import IO, Annotated

import typer

COMMANDS = {"solve": "reproduce", "sensitivity": "sensitivity", "family": "family"}
"""The command of each operation of `springline.schemas.operations` (a test checks that
every operation has one)."""

FileArg = Annotated[str, typer.Argument(help="JSON request file, or - for standard input.")]
TimeLimit = Annotated[
    float | None, typer.Option("--time-limit", help="Solver time limit in seconds.")
]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress on standard error.")]


def _work(operation: str, payload: bytes) -> tuple[str, str, str, int]:
    """What a sweep or family request asks for, in words: (while running, when done, the
    unit counted, how many: the engine's count replaces it once it is set up)."""
    try:
        body = json.loads(payload)
    except ValueError:
        body = {}
    body = body if isinstance(body, dict) else {}
    if operation == "sensitivity":
        n = body.get("samples", "the")
        return (
            f"sweeping p*(u) of {body.get('constraint', '?')!r}: {n} samples",
            f"{n} samples of {body.get('constraint', '?')!r} in {{seconds:.2f}} s",
            "samples",
            n if isinstance(n, int) else 0,
        )
    levels = body.get("levels")
    n = len(levels) if isinstance(levels, list) else "the"
    return (
        f"family: {n} obstacle confidence levels",
        f"{n} levels in {{seconds:.2f}} s",
        "levels",
        n if isinstance(n, int) else 0,
    )


def _run_reported(
    operation: str,
    payload: bytes,
    time_limit: float | None,
    quiet: bool,
    stream: IO[str] | None = None,
) -> str:
    """`run` with a bar of the samples (levels) done and the elapsed time on a terminal,
    fed by the engine's progress callback (silent otherwise: no callback at all)."""
    from .progress import Reporter

    reporter = Reporter(quiet, stream)
    if not reporter.enabled:
        return run(operation, payload, time_limit)
    doing, done, unit, total = _work(operation, payload)
    with reporter.bar(doing, total or None, count=unit, done=done) as update:
        return run(
            operation,
            payload,
            time_limit,
            progress=lambda d, t: update(d, total=t),
        )


def _read(path: str) -> bytes:
    if path == "-":
        return sys.stdin.buffer.read()
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        from springline.schemas.errors import EXIT_INVALID, problem_document

        doc = problem_document(
            "invalid-input", f"cannot read {path}: {exc.strerror}", ["file"], msg=str(exc.strerror)
        )
        _refuse(doc.model_dump(exclude_none=True), EXIT_INVALID)
        raise  # unreachable


def _refuse(document: dict, code: int) -> None:
    sys.stderr.write(json.dumps(document, indent=2) + "\n")
    raise typer.Exit(code)


def _quiet() -> None:
    """The service's log of an unexpected error (its traceback) stays out of the terminal:
    the problem document on standard error says what went wrong."""
    import logging

    logging.getLogger("springline.service").addHandler(logging.NullHandler())


def run(
    operation: str,
    payload: bytes,
    time_limit: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> str:
    """Validate, run and serialise one operation exactly as REST and zenoh do (the service's
    application layer); a refusal exits with its problem document and exit code.
    `progress` is the engine's progress callback (sensitivity and family)."""
    from springline.schemas import ProblemDocument
    from springline.schemas.errors import exit_code
    from springline.service.app.operations import answer

    _quiet()
    out = answer(operation, payload, time_limit=time_limit, progress=progress)  # type: ignore[arg-type]
    if not out.ok:
        doc = ProblemDocument.model_validate_json(out.body)
        _refuse(doc.model_dump(exclude_none=True), exit_code(doc))
    return out.body.decode()


def _problem_of(exc: Exception):
    """The problem document of a failed plot: malformed JSON or a bad `--levels` is
    invalid input, everything else maps as on every transport."""
    import json as json_module

    from springline.cli.plotting import LevelsError
    from springline.schemas.errors import problem_document
    from springline.service.app.problems import problem_for

    _quiet()
    if isinstance(exc, json_module.JSONDecodeError):
        return problem_document("invalid-input", f"malformed JSON: {exc}", ["body"])
    if isinstance(exc, LevelsError):
        return problem_document("invalid-input", str(exc), ["levels"])
    return problem_for(exc)


def _exit_code(doc) -> int:
    from springline.schemas.errors import exit_code

    return exit_code(doc)


def register(app: typer.Typer) -> None:
    """Add the engine commands to `app`."""

    @app.command()
    def solve(file: FileArg, time_limit: TimeLimit = None) -> None:
        """Solve a Problem: reproduction, every dual, confidence, clearance."""
        typer.echo(run(COMMANDS["solve"], _read(file), time_limit))

    @app.command()
    def sensitivity(file: FileArg, time_limit: TimeLimit = None, quiet: Quiet = False) -> None:
        """Perturbation sweep of one constraint (a SensitivityRequest); on a terminal's
        standard error, a bar of the samples done (computed here by the engine)."""
        payload = _read(file)
        typer.echo(_run_reported(COMMANDS["sensitivity"], payload, time_limit, quiet))

    @app.command()
    def family(file: FileArg, time_limit: TimeLimit = None, quiet: Quiet = False) -> None:
        """Reproductions at several obstacle confidence levels (a FamilyRequest); on a
        terminal's standard error, a bar of the levels done (computed here by the engine)."""
        payload = _read(file)
        typer.echo(_run_reported(COMMANDS["family"], payload, time_limit, quiet))

    @app.command()
    def plot(
        file: FileArg,
        output: Annotated[Path, typer.Option("--output", "-o", help="PNG to write.")] = Path(
            "springline.png"
        ),
        constraint: Annotated[
            str | None,
            typer.Option(
                help="Constraint whose p*(u) to draw (default: the "
                "most binding active point constraint)."
            ),
        ] = None,
        levels: Annotated[
            str, typer.Option(help="Obstacle confidence levels to draw, comma separated.")
        ] = "",
    ) -> None:
        """Solve a Problem (or a Sensitivity/Family request) and render it as a PNG."""
        from springline.cli.plotting import render_request

        payload = _read(file)
        try:
            path = render_request(payload, output, constraint=constraint, levels=levels)
        except Exception as exc:  # every refusal (and any failure) as its problem document
            doc = _problem_of(exc)
            _refuse(doc.model_dump(exclude_none=True), _exit_code(doc))
            raise  # unreachable
        typer.echo(str(path))

    @app.command()
    def quickstart(
        output: Annotated[
            Path, typer.Option("--output", "-o", help="Folder for the report.")
        ] = Path("out/quickstart"),
    ) -> None:
        """Solve and analyse the paper's 1-D via-point example on embedded defaults."""
        from springline.cli.quickstart import main

        main(output)
