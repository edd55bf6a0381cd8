"""CLI commands for looking at things: `urdf` (the robot's URDF, for RViz and friends) and
`view` (a Problem and its Reproduction in a local browser page served by viser).

Heavy imports (viser, the engine, the bridge's model) stay inside the commands so that
`springline --help` stays fast. Registered by main.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    """Add `urdf` and `view` to `app`."""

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

    @app.command()
    def view(
        file: Annotated[
            Path,
            typer.Argument(help='JSON file: a Problem, or {"problem": ..., "reproduction": ...}.'),
        ],
        port: Annotated[int, typer.Option("--port", help="HTTP/websocket port.")] = 8080,
        host: Annotated[str, typer.Option("--host", help="Address to listen on.")] = "127.0.0.1",
        levels: Annotated[
            str,
            typer.Option(help="Obstacle confidence levels of the family slider, comma separated."),
        ] = "0,0.25,0.5,0.75,1",
        robot: Annotated[
            str | None,
            typer.Option(help="Also draw this arm at its rest posture (jaco2), base frame."),
        ] = None,
    ) -> None:
        """Show a Problem and its Reproduction in the browser (viser): duals, confidence,
        p*(u) of any constraint, the family over obstacle confidence."""
        from springline.viewer.app import serve_forever

        serve_forever(
            file,
            host=host,
            port=port,
            levels=[float(v) for v in levels.split(",")],
            robot=robot,
        )
