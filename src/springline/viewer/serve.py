"""Serve `springline view` until Ctrl-C: a Problem scene (file or service), a replay, a live
robot, or a Problem with an arm beside it, on one viser server.

Start order, for the first scene's sake: the file is read and the solve and family started
in a forked process (`solving.start`) before viser is even imported; the server then starts
and draws what needs no solve while the child works; the reproduction follows.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import viser

    from springline.schemas import Problem, Reproduction

    from .solving import Pending


@dataclass(frozen=True)
class ViewOptions:
    """What to show and where; at most one motion source (replay or live)."""

    file: Path | None = None
    service: str | None = None
    skill: str | None = None
    reproduction: str | None = None
    replay: Path | None = None
    live: str | None = None
    robot: str | None = None
    connect: list[str] = field(default_factory=list)
    levels: list[float] = field(default_factory=list)
    host: str = "127.0.0.1"
    port: int = 8080


@dataclass(frozen=True)
class Prepared:
    """A Problem scene read and being solved: its problem, title, whether the view solves
    it, and the pending reproduction and family."""

    problem: Problem
    title: str
    solved_here: bool
    pending: Pending


def prepare(opts: ViewOptions) -> Prepared | None:
    """Read the Problem scene `opts` asks for (file or service) and start its solve and
    family (`solving.start`: call it before any thread starts); None without a scene."""
    from .solving import start

    rep: Reproduction | None
    if opts.file is not None:
        import json

        from .load import parse

        problem, rep = parse(json.loads(opts.file.read_bytes()))
        title = opts.file.name
    elif opts.service is not None:
        from .sources import from_service

        scene = from_service(opts.service, opts.skill or "", opts.reproduction or "")
        problem, rep = scene.problem, scene.reproduction
        title = f"{opts.skill} / {opts.reproduction}"
    else:
        return None
    return Prepared(problem, title, rep is None, start(problem, rep, opts.levels))


def build(
    server: viser.ViserServer,
    opts: ViewOptions,
    session: object = None,
    prepared: Prepared | None = None,
) -> list[object]:
    """Put everything `opts` asks for on `server` (the scene `prepared` read, else read
    here); the views made (Viewer, ReplayView, LiveView, or the static arm's handles)."""
    views: list[object] = []
    if prepared is None:
        prepared = prepare(opts)
    if prepared is not None:
        from .app import Viewer

        view = Viewer(
            server, prepared.problem, title=prepared.title, solved_here=prepared.solved_here
        )
        view.finish(prepared.pending.result())
        views.append(view)
    if opts.replay is not None:
        from springline.recording.replay import read

        from .replay import ReplayView

        views.append(ReplayView(server, read(opts.replay), opts.robot))
    elif opts.live is not None:
        from .live import LiveView

        views.append(LiveView(server, session, opts.live, opts.robot or "jaco2"))
    elif opts.robot is not None:
        from .robot import draw_robot

        views.append(draw_robot(server, opts.robot))
    return views


def serve_forever(opts: ViewOptions) -> None:
    """Build the view, print its address, serve until Ctrl-C."""
    prepared = prepare(opts)  # first: it may fork, and nothing below may run in the child
    session = None
    if opts.live is not None:
        from springline.bridge.zenoh_config import DEFAULT_BRIDGE_LISTEN, open_session

        session = open_session([], opts.connect or [DEFAULT_BRIDGE_LISTEN])
    import viser

    server = viser.ViserServer(host=opts.host, port=opts.port, label="Springline", verbose=False)
    try:
        from springline.cli.progress import Reporter  # a spinner on a terminal, else silent

        with Reporter().step("solving, computing the family, reading…", "ready in {seconds:.1f} s"):
            views = build(server, opts, session, prepared)
        print(
            f"springline view: http://{opts.host}:{server.get_port()}/ (Ctrl-C to stop)", flush=True
        )
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
        for view in views:
            close = getattr(view, "close", None)
            if close is not None:
                close()
    finally:
        server.stop()
        if session is not None:
            session.close()
