"""Colours and small matplotlib figures for the GUI panel (rendered to RGBA arrays: the
panel shows them as images, which needs nothing from outside the machine)."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np

from springline.schemas import Reproduction, SensitivityResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CMAP = "viridis"
FREE = np.array([190, 190, 190], dtype=np.uint8)
"""Colour of a node that no active or critical constraint acts on."""


def node_confidence(rep: Reproduction, n: int) -> np.ndarray:
    """Per node, the least confidence of the constraints shaping it (active point
    constraints, critical obstacle constraints); NaN where none does."""
    out = np.full(n, np.nan)
    for c in rep.constraints:
        shaping = c.active if c.kind == "point" else bool(c.critical)
        if not shaping or c.confidence is None:
            continue
        j = c.node
        out[j] = c.confidence if np.isnan(out[j]) else min(out[j], c.confidence)
    return out


def confidence_colours(conf: np.ndarray) -> np.ndarray:
    """RGB uint8 (n, 3) of confidences in [0, 1] on the colour scale; NaN gets `FREE`."""
    from matplotlib import colormaps

    conf = np.asarray(conf, dtype=float)
    rgba = colormaps[CMAP](np.clip(np.nan_to_num(conf, nan=0.0), 0.0, 1.0))
    rgb = (rgba[:, :3] * 255).round().astype(np.uint8)
    rgb[np.isnan(conf)] = FREE
    return rgb


def _render(fig: Figure) -> np.ndarray:
    """The figure as an RGB uint8 array (then closed)."""
    import matplotlib.pyplot as plt
    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    buf.seek(0)
    return np.asarray(Image.open(buf).convert("RGB"))


def colour_bar() -> np.ndarray:
    """The confidence scale as a horizontal colour bar, with the colour of free nodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=(3.2, 0.95))
    fig.subplots_adjust(left=0.05, right=0.95, bottom=0.5, top=0.72)
    bar = fig.colorbar(
        ScalarMappable(Normalize(0, 1), colormaps[CMAP]), cax=ax, orientation="horizontal"
    )
    bar.set_ticks([0, 0.25, 0.5, 0.75, 1.0])
    bar.ax.tick_params(labelsize=7)
    ax.set_title("node confidence (least over its constraints)", fontsize=7)
    fig.legend(
        handles=[Patch(color=FREE / 255, label="no active constraint")],
        loc="lower center",
        fontsize=7,
        frameon=False,
        bbox_to_anchor=(0.5, -0.08),
    )
    return _render(fig)


def sweep_plot(sweep: SensitivityResult) -> np.ndarray:
    """p*(u), its lower bound p*(u0) - lambda (u - u0) and u_upper, as an RGB image."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    u = np.array([s.u for s in sweep.samples])
    p = np.array([s.objective for s in sweep.samples])
    lb = np.array([s.lower_bound for s in sweep.samples])
    fig, ax = plt.subplots(figsize=(3.4, 2.6))
    ax.plot(u, p, "C0", lw=2, label="p*(u)")
    ax.plot(u, lb, "C1--", lw=1.4, label="p*(0) − λu")
    if sweep.u_upper is not None:
        ax.axvline(sweep.u_upper, color="0.35", ls=":", label=f"u_upper = {sweep.u_upper:.4g}")
    pad = 0.1 * float(np.ptp(p)) + 1e-12
    ax.set_ylim(float(p.min()) - pad, float(p.max()) + pad)
    ax.set_xlabel(f"perturbation u of {sweep.constraint!r}", fontsize=8)
    ax.set_ylabel("p*(u)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"λ = {sweep.dual0:.4g}", fontsize=8)
    fig.tight_layout()
    return _render(fig)
