"""The one `springline` command."""

from __future__ import annotations

import typer

app = typer.Typer(no_args_is_help=True, help="Springline: confidence-based skill reproduction.")


@app.callback()
def _root() -> None:
    """Springline: confidence-based skill reproduction."""
