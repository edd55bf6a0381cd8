"""The one `springline` command: each group of subcommands lives in its own module."""

from __future__ import annotations

from typing import Annotated

import typer

from . import demo, estop, health, record, robot, serve, skills, solve, topology, view

app = typer.Typer(
    no_args_is_help=True,
    # `--install-completion` / `--show-completion` (bash, zsh, fish, PowerShell)
    add_completion=True,
    # Plain help: typer's rich help imports rich's markdown, table and traceback modules
    # (about 0.3 s), more than the rest of `springline --help` together.
    rich_markup_mode=None,
    help="Springline: confidence-based skill reproduction through perturbation analysis.",
)

for _module in (solve, serve, skills, health, robot, estop, demo, view, record, topology):
    _module.register(app)


def _installed_version() -> str:
    from importlib.metadata import version as _version

    return _version("springline")


def _print_version(value: bool) -> None:
    if value:
        typer.echo(_installed_version())
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_print_version,
            is_eager=True,
            help="Print the installed Springline version and exit.",
        ),
    ] = False,
) -> None:
    """Springline: confidence-based skill reproduction through perturbation analysis."""


@app.command()
def version() -> None:
    """Print the installed Springline version."""
    typer.echo(_installed_version())
