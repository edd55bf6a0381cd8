"""The README's Python example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def test_readme_python_blocks_run() -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "the README shows Python code"
    for code in blocks:
        namespace: dict = {}
        exec(compile(code, str(README), "exec"), namespace)
        rep = namespace.get("rep")
        if rep is not None:
            assert rep.solver.status == "optimal"
            assert rep.clearance is not None and rep.clearance >= 0.0
            assert namespace["sweep"].u_upper is not None
