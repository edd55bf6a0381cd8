"""CLI commands for looking at things: `urdf` (the robot's URDF, for RViz and friends) and
`view` (a Problem and its Reproduction in a local browser page served by viser).

Heavy imports (viser, the engine, the bridge's model) stay inside the commands so that
`springline --help` stays fast. Registered by main.py.
"""

from __future__ import annotations

from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    """Add `urdf` to `app`."""

    @app.command()
    def urdf(
        robot: Annotated[str, typer.Option("--robot", help="Robot model (jaco2).")] = "jaco2",
    ) -> None:
        """Print the robot's URDF (the one the bridge's kinematics use) on standard output."""
        from springline.bridge.model import ROBOTS, urdf_text

        if robot not in ROBOTS:
            typer.echo(f"unknown robot {robot!r}; known: {', '.join(sorted(ROBOTS))}", err=True)
            raise typer.Exit(2)
        typer.echo(urdf_text(robot), nl=False)
