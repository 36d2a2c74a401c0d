"""The SCField export's 3-D view: one episode's tool points coloured by part or by contact probability, the
predicted force arrows, a slider through its frames (docs/fields-format.md; the report's section)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import plotly.graph_objects as go

from report.figures import FORCE_COLOR, FORCE_THRESHOLD, PROB_COLORSCALE, TEMPLATE, _shared_axes

#: one colour per part (plotly's qualitative "Plotly" palette), cycled past ten parts
PART_COLORS = (
    "#636efa",
    "#ef553b",
    "#00cc96",
    "#ab63fa",
    "#ffa15a",
    "#19d3f3",
    "#ff6692",
    "#b6e880",
    "#ff97ff",
    "#fecb52",
)
DIGITS = 5  # 10 µm and 10 µN: plenty for a view, and the page stays small


def _round(a: np.ndarray) -> list:
    return np.round(np.asarray(a, dtype=np.float64), DIGITS).tolist()


def _frame_traces(
    xyz: np.ndarray,
    part: np.ndarray,
    names: Sequence[str],
    prob: np.ndarray,
    force: np.ndarray,
    scale: float,
    threshold: float,
) -> list[go.Scatter3d]:
    """Points by part, points by contact probability, force shafts (one line, broken at None) of one frame."""
    x, y, z = (_round(xyz[:, k]) for k in range(3))
    by_part = go.Scatter3d(
        x=x,
        y=y,
        z=z,
        mode="markers",
        name="part",
        marker={"size": 3, "color": [PART_COLORS[p % len(PART_COLORS)] for p in part]},
        text=[names[p] for p in part],
        hovertemplate="%{text}<extra>part</extra>",
    )
    by_contact = go.Scatter3d(
        x=x,
        y=y,
        z=z,
        mode="markers",
        name="contact",
        customdata=_round(prob),
        marker={
            "size": 3,
            "color": _round(prob),
            "cmin": 0.0,
            "cmax": 1.0,
            "colorscale": PROB_COLORSCALE,
            "colorbar": {"title": {"text": "c"}},
        },
        hovertemplate="c = %{customdata:.3f}<extra>contact</extra>",
    )
    keep = np.linalg.norm(force, axis=1) > threshold
    shaft: list = []
    for p, f in zip(xyz[keep], force[keep], strict=True):
        shaft += [p, p + f * scale, None]
    cols = (
        [[None if s is None else round(float(s[k]), DIGITS) for s in shaft] for k in range(3)]
        if shaft
        else [[], [], []]
    )
    arrows = go.Scatter3d(
        x=cols[0],
        y=cols[1],
        z=cols[2],
        mode="lines",
        name="force",
        hoverinfo="skip",
        line={"color": FORCE_COLOR, "width": 4},
    )
    return [by_part, by_contact, arrows]


def episode_view(
    xyz: np.ndarray,
    part: np.ndarray,
    part_names: Sequence[str],
    prob: np.ndarray,
    force: np.ndarray,
    time: np.ndarray,
    title: str,
    force_threshold: float = FORCE_THRESHOLD,
    arrow_fraction: float = 0.2,
) -> go.Figure:
    """Frames (F) of points xyz (F, P, 3) m, their part index (F, P), contact probability (F, P) and force
    (F, P, 3) N; a slider scrubs through the frames (labelled by time (F,) s), buttons switch the colouring. One
    metres-per-newton and one set of axes for every frame (the largest force spans arrow_fraction of the cloud)."""
    if not len(xyz):
        raise ValueError("episode_view: expected at least one frame, found none")
    mag = np.linalg.norm(force, axis=-1)
    extent = float(np.ptp(xyz.reshape(-1, 3), axis=0).max()) or 1.0
    scale = arrow_fraction * extent / float(mag.max()) if mag.max() > 0 else 0.0
    traces = [
        _frame_traces(xyz[k], part[k], part_names, prob[k], force[k], scale, force_threshold) for k in range(len(xyz))
    ]
    fig = go.Figure(
        data=traces[0], frames=[go.Frame(data=t, traces=[0, 1, 2], name=str(k)) for k, t in enumerate(traces)]
    )
    fig.data[1].visible = False
    tips = (xyz + force * scale * (mag > force_threshold)[..., None]).reshape(-1, 3)
    step = {"mode": "immediate", "frame": {"duration": 0, "redraw": True}, "transition": {"duration": 0}}
    fig.update_layout(
        title=title,
        template=TEMPLATE,
        height=620,
        showlegend=False,
        margin={"l": 0, "r": 0, "t": 60, "b": 0},
        scene=_shared_axes(xyz.reshape(-1, 3), [tips]),
        annotations=[
            {
                "text": "parts: "
                + "  ".join(
                    f"<span style='color:{PART_COLORS[k % len(PART_COLORS)]}'>&#9632;</span> {n}"
                    for k, n in enumerate(part_names)
                ),
                "x": 0.0,
                "y": 1.0,
                "xref": "paper",
                "yref": "paper",
                "xanchor": "left",
                "showarrow": False,
            }
        ],
        updatemenus=[
            {
                "type": "buttons",
                "direction": "right",
                "x": 1.0,
                "y": 1.06,
                "xanchor": "right",
                "buttons": [
                    {"label": "colour by part", "method": "restyle", "args": [{"visible": [True, False, True]}]},
                    {"label": "colour by contact", "method": "restyle", "args": [{"visible": [False, True, True]}]},
                ],
            }
        ],
        sliders=[
            {
                "currentvalue": {"prefix": "t = "},
                "pad": {"t": 10},
                "steps": [
                    {"label": f"{float(t):.2f} s", "method": "animate", "args": [[str(k)], step]}
                    for k, t in enumerate(time)
                ],
            }
        ],
    )
    return fig
