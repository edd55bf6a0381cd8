"""The demo's report without the processes: built from the engine's answer to the paper's
box-opening problem and the real Jaco2 recording (its joint states as the executed motion),
then checked for what a reader needs: full precision in JSON, rounded figures in print, and a
figure with labelled axes, markers, confidence colours and a legend over no panel."""

from __future__ import annotations

import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

from springline import engine
from springline.bridge.model import RobotModel
from springline.cli.demo_report import DemoRun, build_report, summary, write_report
from springline.cli.plotting import demo_figure
from springline.engine.examples import jaco_box_problem, recording
from springline.schemas.service import StoredReproduction

SIGMA = 0.5


@pytest.fixture(scope="module")
def built() -> tuple[dict, dict]:
    """(report, the arrays the figure takes)."""
    problem = jaco_box_problem(confidence=SIGMA)
    result = engine.solve(problem)
    with h5py.File(recording("jaco_box_pushing.h5"), "r") as f:
        positions = np.asarray(f["cartesian_info/positions"], dtype=float)
        joints = np.asarray(f["joint_state_info/joint_positions"], dtype=float)
    stamps = np.arange(len(joints)) * 0.1
    run = DemoRun(
        skill_id="sk-report",
        skill_name="box-opening",
        sigma=SIGMA,
        recorded=positions,
        nodes=np.asarray(problem.demonstrations[0].points),
        stored=StoredReproduction(
            id="rp-report", skill_id="sk-report", created_at=0.0, request={}, result=result
        ),
        plan={"execution": "e-report", "duration": float(stamps[-1]), "joint_path": joints[::5]},
        states=[{"position": q, "stamp": s} for q, s in zip(joints, stamps, strict=True)],
        statuses=[{"execution": "e-report", "state": "done", "tracking_error": 2e-4}],
        final={"state": "done", "period_p50": 0.01, "period_p99": 0.0103, "commands": 10},
    )
    report, tool = build_report(run, RobotModel("jaco2"))
    arrays = {
        "recorded": positions,
        "path": np.asarray(result.reproduction),
        "tool": tool,
        "centers": np.array([c.center for c in problem.constraints]),
        "q": joints,
        "t": stamps,
    }
    return report, arrays


def test_report_json_keeps_every_constraint_at_full_precision(built, tmp_path: Path) -> None:
    report, _ = built
    written = json.loads(write_report(tmp_path, report).read_text())
    result = engine.solve(jaco_box_problem(confidence=SIGMA))
    rows = written["reproduction"]["constraints"]
    assert [r["id"] for r in rows] == [c.id for c in result.constraints]
    for row, c in zip(rows, result.constraints, strict=True):
        assert (row["dual"], row["u_upper"], row["confidence"]) == (c.dual, c.u_upper, c.confidence)
    assert written["reproduction"]["confidence"] == result.confidence
    assert written["skill"]["id"] == "sk-report" and written["reproduction"]["id"] == "rp-report"
    assert written["execution"]["max_tracking_error_m"] == 2e-4
    assert written["execution"]["joint_limit_violations"] == 0  # the arm's own recording


def test_summary_is_rounded(built) -> None:
    report, _ = built
    text = "\n".join(summary(report))
    assert f"confidence {report['reproduction']['confidence']:.3f}" in text
    assert not re.findall(r"\d+\.\d{5,}", text)
    shaping = report["reproduction"]["shaping"]
    assert shaping and all(re.search(rf"^\s+{cid}\s", text, flags=re.M) for cid in shaping)


def test_figure_shows_the_paper(built) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    report, arrays = built
    fig = demo_figure(report, **arrays)
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
        ax3 = next(ax for ax in panels if ax.name == "3d")
        assert [ax3.get_xlabel(), ax3.get_ylabel(), ax3.get_zlabel()] == [
            "x (m)",
            "y (m)",
            "z (m)",
        ]
        # one legend, for the figure, over none of the panels
        assert all(ax.get_legend() is None for ax in fig.axes)
        (legend,) = fig.legends
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            assert not box.overlaps(ax.get_window_extent(renderer)), ax.get_title()
        labels = [t.get_text() for t in legend.get_texts()]
        for wanted in ("start", "goal", "via", "demonstration", "reproduction", "executed"):
            assert any(wanted in label for label in labels), wanted
        # the reproduction coloured by confidence: shaping and free segments differ in colour
        top = next(ax for ax in panels if ax.get_xlabel() == "x (m)" and ax.name != "3d")
        (colored,) = [c for c in top.collections if isinstance(c, LineCollection)]
        colours = np.unique(np.round(colored.get_colors(), 6), axis=0)
        assert len(colored.get_segments()) == len(arrays["path"]) - 1 and len(colours) > 5
        assert any("confidence" in ax.get_ylabel() for ax in fig.axes)  # the colour bar
    finally:
        plt.close(fig)
