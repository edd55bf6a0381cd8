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
            Path | None,
            typer.Argument(help='JSON file: a Problem, or {"problem": ..., "reproduction": ...}.'),
        ] = None,
        port: Annotated[int, typer.Option("--port", help="HTTP/websocket port.")] = 8080,
        host: Annotated[str, typer.Option("--host", help="Address to listen on.")] = "127.0.0.1",
        levels: Annotated[
            str,
            typer.Option(help="Obstacle confidence levels of the family slider, comma separated."),
        ] = "0,0.25,0.5,0.75,1",
        robot: Annotated[
            str | None,
            typer.Option(help="Draw this arm (jaco2): at rest, or moving with --replay or --live."),
        ] = None,
        replay: Annotated[
            Path | None,
            typer.Option(help="Play back an MCAP recording (springline record, bridge --record)."),
        ] = None,
        live: Annotated[
            str | None,
            typer.Option(help="Follow this robot key live over zenoh: joint_state, plans, status."),
        ] = None,
        connect: Annotated[
            list[str] | None,
            typer.Option("--connect", help="Zenoh endpoint for --live (repeatable)."),
        ] = None,
        service: Annotated[
            str | None,
            typer.Option(
                help="Service URL: show a stored skill reproduction (--skill, --reproduction)."
            ),
        ] = None,
        skill: Annotated[str | None, typer.Option(help="Skill id on --service.")] = None,
        reproduction: Annotated[
            str | None, typer.Option(help="Stored reproduction id on --service.")
        ] = None,
    ) -> None:
        """Show a Problem and its Reproduction in the browser (viser): duals, confidence,
        p*(u) of any constraint, the family over obstacle confidence; or the arm moving,
        replayed from a recording or live, with the planned and executed tool paths."""
        from springline.viewer.serve import ViewOptions, serve_forever

        if replay is not None and live is not None:
            _usage("--replay and --live are two sources of motion: give one")
        if file is not None and service is not None:
            _usage("FILE and --service are two sources of a scene: give one")
        if service is not None and not (skill and reproduction):
            _usage("--service needs --skill and --reproduction")
        if file is None and service is None and replay is None and live is None:
            _usage("nothing to show: give FILE, --service, --replay or --live")
        try:
            parsed = [float(v) for v in levels.split(",")]
        except ValueError:
            _usage(f"--levels must be comma-separated numbers, got {levels!r}")
        serve_forever(
            ViewOptions(
                file=file,
                service=service,
                skill=skill,
                reproduction=reproduction,
                replay=replay,
                live=live,
                robot=robot,
                connect=connect or [],
                levels=parsed,
                host=host,
                port=port,
            )
        )


def _usage(message: str) -> None:
    """Say what is wrong with the command line and exit 2."""
    typer.echo(f"springline view: {message}", err=True)
    raise typer.Exit(2)
