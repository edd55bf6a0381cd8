"""`springline view --service URL --skill ID --reproduction ID`: a stored skill reproduction
fetched from a real service process (SQLite store, loopback) through the SDK and drawn."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import viser

sys.path.insert(0, str(Path(__file__).parents[1] / "service"))

from service_support import ServiceProcess

from springline.client import Client
from springline.viewer.app import Viewer
from springline.viewer.serve import ViewOptions, build

from .problems import box_problem


def test_a_stored_reproduction_is_drawn_as_the_service_solved_it() -> None:
    problem = box_problem()
    defaults = {"stretch": problem.stretch, "bend": problem.bend, "nodes": problem.n_nodes}
    asked = {
        "constraints": [c.model_dump(exclude_none=True) for c in problem.constraints],
        "obstacles": [o.model_dump(exclude_none=True) for o in problem.obstacles],
        "obstacle_confidence": 0.5,
    }
    with ServiceProcess(workers=1) as svc, Client(svc.url, timeout=120.0) as client:
        demos = [d.model_dump(exclude_none=True) for d in problem.demonstrations]
        skill = client.create_skill("arc", demos, defaults)
        stored = client.reproduce_skill(skill.id, asked)
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        try:
            opts = ViewOptions(service=svc.url, skill=skill.id, reproduction=stored.id)
            (view,) = build(server, opts)
        finally:
            server.stop()
    assert isinstance(view, Viewer)
    assert view.problem.n_nodes == problem.n_nodes
    assert [c.id for c in view.problem.constraints] == [c.id for c in problem.constraints]
    np.testing.assert_allclose(view.reproduction.reproduction, stored.result.reproduction)
    shaped = view.handles["/reproduction/nodes"]
    free = view.handles["/reproduction/nodes_free"]
    assert len(shaped.points) + len(free.points) == problem.n_nodes
    assert view.critical_nodes(view.reproduction) == sorted(
        {c.node for c in stored.result.constraints if c.kind == "obstacle" and c.critical}
    )
