"""Colours, the colour bar and the p*(u) chart of the GUI panel, with numpy and viser alone.

Nothing here imports matplotlib: it costs ~0.8 s at start, more than the rest of the first
scene's own work. The viridis scale is matplotlib's own table (a test compares them), the
colour bar an HTML gradient of it, p*(u) viser's uPlot chart (bundled in viser's client,
so the page still needs nothing from outside the machine).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from springline.schemas import Reproduction, SensitivityResult

VIRIDIS = np.frombuffer(
    bytes.fromhex(
        "44015444025645045745055946075a46085c460a5d460b5e470d60470e61471063471164471365481467"
        "48166848176948186a481a6c481b6d481c6e481d6f481f70482071482173482374482475482576482677"
        "482878482979472a7a472c7a472d7b472e7c472f7d46307e46327e46337f463480453581453781453882"
        "443983443a83443b84433d84433e85423f854240864241864142874144874045884046883f47883f4889"
        "3e49893e4a893e4c8a3d4d8a3d4e8a3c4f8a3c508b3b518b3b528b3a538b3a548c39558c39568c38588c"
        "38598c375a8c375b8d365c8d365d8d355e8d355f8d34608d34618d33628d33638d32648e32658e31668e"
        "31678e31688e30698e306a8e2f6b8e2f6c8e2e6d8e2e6e8e2e6f8e2d708e2d718e2c718e2c728e2c738e"
        "2b748e2b758e2a768e2a778e2a788e29798e297a8e297b8e287c8e287d8e277e8e277f8e27808e26818e"
        "26828e26828e25838e25848e25858e24868e24878e23888e23898e238a8d228b8d228c8d228d8d218e8d"
        "218f8d21908d21918c20928c20928c20938c1f948c1f958b1f968b1f978b1f988b1f998a1f9a8a1e9b8a"
        "1e9c891e9d891f9e891f9f881fa0881fa1881fa1871fa28720a38620a48621a58521a68522a78522a884"
        "23a98324aa8325ab8225ac8226ad8127ad8128ae8029af7f2ab07f2cb17e2db27d2eb37c2fb47c31b57b"
        "32b67a34b67935b77937b87838b9773aba763bbb753dbc743fbc7340bd7242be7144bf7046c06f48c16e"
        "4ac16d4cc26c4ec36b50c46a52c56954c56856c66758c7655ac8645cc8635ec96260ca6063cb5f65cb5e"
        "67cc5c69cd5b6ccd5a6ece5870cf5773d05675d05477d1537ad1517cd2507fd34e81d34d84d44b86d549"
        "89d5488bd6468ed64590d74393d74195d84098d83e9bd93c9dd93ba0da39a2da37a5db36a8db34aadc32"
        "addc30b0dd2fb2dd2db5de2bb8de29bade28bddf26c0df25c2df23c5e021c8e020cae11fcde11dd0e11c"
        "d2e21bd5e21ad8e219dae319dde318dfe318e2e418e5e419e7e419eae51aece51befe51cf1e51df4e61e"
        "f6e620f8e621fbe723fde725"
    ),
    dtype=np.uint8,
).reshape(256, 3)
"""matplotlib's viridis (256 entries) as RGB uint8, the table its `colormaps["viridis"]`
looks colours up in."""

FREE = np.array([190, 190, 190], dtype=np.uint8)
"""Colour of a node that no active or critical constraint acts on."""

TICKS = (0.0, 0.25, 0.5, 0.75, 1.0)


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
    """RGB uint8 (n, 3) of confidences in [0, 1] on the viridis scale, looked up as
    matplotlib does (entry floor(256 c), the last for c = 1); NaN gets `FREE`."""
    conf = np.asarray(conf, dtype=float)
    c = np.clip(np.nan_to_num(conf, nan=0.0), 0.0, 1.0)
    rgb = VIRIDIS[np.minimum((c * len(VIRIDIS)).astype(int), len(VIRIDIS) - 1)]
    rgb[np.isnan(conf)] = FREE
    return rgb


def _hex(rgb: np.ndarray) -> str:
    return "#" + bytes(int(v) for v in rgb).hex()


def colour_bar_html() -> str:
    """The confidence scale as HTML: a CSS gradient through the scale, its ticks, and the
    colour of free nodes."""
    stops = ", ".join(
        f"{_hex(VIRIDIS[i])} {100 * i / (len(VIRIDIS) - 1):.1f}%" for i in range(0, 256, 15)
    )
    stops += f", {_hex(VIRIDIS[-1])} 100%"
    ticks = "".join(
        f'<span style="position:absolute;left:{100 * t:g}%;transform:translateX(-{100 * t:g}%)">'
        f"{t:g}</span>"
        for t in TICKS
    )
    return (
        '<div style="font-size:0.75em;padding:0 0.5em">'
        '<div style="text-align:center">node confidence (least over its constraints)</div>'
        '<div style="height:0.9em;border-radius:2px;'
        f'background:linear-gradient(to right, {stops})"></div>'
        f'<div style="position:relative;height:1.3em">{ticks}</div>'
        f'<div><span style="display:inline-block;width:0.8em;height:0.8em;border-radius:50%;'
        f'background:{_hex(FREE)};vertical-align:middle"></span> no active constraint</div>'
        "</div>"
    )


def sweep_chart(
    sweep: SensitivityResult,
) -> tuple[tuple[np.ndarray, ...], tuple[Any, ...], tuple[float, float]]:
    """p*(u), its lower bound p*(u0) - lambda (u - u0) and a vertical line at u_upper, as the
    data, series and y range of viser's uPlot chart.

    The line is two extra x values at u_upper where only it has values; the curves are NaN
    there and span the gap to their true samples on either side. uPlot's automatic range
    does not skip NaN, so the y range is given: p*(u)'s own, padded by a tenth (the lower
    bound may leave it, as in `springline plot`)."""
    u = np.array([s.u for s in sweep.samples])
    p = np.array([s.objective for s in sweep.samples])
    lb = np.array([s.lower_bound for s in sweep.samples])
    pad = 0.1 * float(np.ptp(p)) + 1e-12
    y_range = (float(p.min()) - pad, float(p.max()) + pad)
    curve = {"spanGaps": True, "points": {"show": False}}
    series: list[dict[str, Any]] = [
        {"label": "u"},
        {"label": "p*(u)", "stroke": "#1f77b4", "width": 2, **curve},
        {"label": "p*(u0) - λ(u - u0)", "stroke": "#ff7f0e", "dash": [6, 4], **curve},
    ]
    data = [u, p, lb]
    if sweep.u_upper is not None:
        at = int(np.searchsorted(u, sweep.u_upper))
        data = [np.insert(a, at, [np.nan, np.nan]) for a in (u, p, lb)]
        data[0][at : at + 2] = sweep.u_upper
        line = np.full(len(data[0]), np.nan)
        line[at : at + 2] = y_range
        data.append(line)
        series.append(
            {"label": f"u_upper = {sweep.u_upper:.4g}", "stroke": "#595959", "dash": [2, 3]}
        )
    return tuple(data), tuple(series), y_range
