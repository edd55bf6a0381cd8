"""The one `springline` command: each group of subcommands lives in its own module."""

from __future__ import annotations

import typer

from . import demo, estop, record, robot, serve, solve, topology, view

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    # Plain help: typer's rich help imports rich's markdown, table and traceback modules
    # (about 0.3 s), more than the rest of `springline --help` together.
    rich_markup_mode=None,
    help="Springline: confidence-based skill reproduction through perturbation analysis.",
)

for _module in (solve, serve, robot, estop, demo, view, record, topology):
    _module.register(app)


@app.command()
def version() -> None:
    """Print the installed Springline version."""
    from importlib.metadata import version as _version

    typer.echo(_version("springline"))
