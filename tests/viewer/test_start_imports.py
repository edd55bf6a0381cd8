"""What `springline view FILE` imports on its way to the whole first scene: in the serving
process neither matplotlib nor imageio (the panel draws without them) nor the engine and
scipy (the solve and family run in the forked child). A guard on the start time that needs
no clock: each of these costs from a few tenths of a second to more than one."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from springline.viewer.solving import forks

from .problems import box_problem

HEAVY = ("matplotlib", "imageio", "scipy", "springline.engine")

SCRIPT = """
import json, sys
from pathlib import Path
from springline.viewer.serve import ViewOptions, build, prepare
opts = ViewOptions(file=Path(sys.argv[1]), levels=[0.0, 0.5, 1.0], port=0)
prepared = prepare(opts)
import viser
server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
(view,) = build(server, opts, None, prepared)
drawn = {"/reproduction/nodes", "/critical", "/constraints/via"} <= set(view.handles)
print(json.dumps({"drawn": drawn, "levels": view.levels,
                  "loaded": {m: m in sys.modules for m in sys.argv[2:]}}))
server.stop()
"""


@pytest.mark.skipif(not forks(), reason="the view forks its solve on Linux only")
def test_the_serving_process_imports_nothing_heavy(tmp_path: Path) -> None:
    path = tmp_path / "box.json"
    path.write_text(box_problem().model_dump_json())
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(path), *HEAVY],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr
    (line,) = [x for x in done.stdout.splitlines() if x.startswith('{"drawn"')]
    out = json.loads(line)
    assert out["drawn"] and out["levels"] == [0.0, 0.5, 1.0]
    assert not any(out["loaded"].values()), out["loaded"]
