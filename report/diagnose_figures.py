"""Plotly figures of a diagnosis (physics/diagnose): residual by covariate, on the marker grid, by step, quivers."""

from __future__ import annotations

from typing import Any

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from physics.pads import COLS, PADS, ROWS, marker_grid

UM = 1e6  # plots in micrometres: residuals are tens of µm


def where_figure(where: dict[str, list[list[float]]], floor: float) -> go.Figure:
    """One panel per covariate: RMSE of measured − replayed per bin, the noise floor as a dashed line."""
    names = list(where)
    cols = 3
    rows = -(-len(names) // cols)
    fig = make_subplots(rows=rows, cols=cols, subplot_titles=names, vertical_spacing=0.12)
    for i, name in enumerate(names):
        bins = np.array(where[name], dtype=float).reshape(-1, 3)
        centre = (bins[:, 0] + bins[:, 1]) / 2
        r, c = i // cols + 1, i % cols + 1
        fig.add_trace(
            go.Scatter(
                x=centre,
                y=bins[:, 2] * UM,
                mode="lines+markers",
                name=name,
                showlegend=False,
                hovertemplate="%{x:.4g}: %{y:.1f} µm<extra></extra>",
            ),
            row=r,
            col=c,
        )
        fig.add_hline(y=floor * UM, line_dash="dash", line_color="grey", row=r, col=c)
    fig.update_yaxes(title_text="RMSE (µm)", rangemode="tozero")
    fig.update_layout(
        title="Residual RMSE by covariate bin (dashed: noise floor)", height=300 * rows, template="plotly_white"
    )
    return fig


def grid_figure(grid: list[Any]) -> go.Figure:
    """RMSE per marker on each pad's 7 × 9 grid."""
    g = np.asarray(grid, dtype=float) * UM
    fig = make_subplots(rows=1, cols=PADS, subplot_titles=[f"pad {s}" for s in range(PADS)])
    for s in range(PADS):
        fig.add_trace(
            go.Heatmap(
                z=g[s],
                x=list(range(COLS)),
                y=list(range(ROWS)),
                coloraxis="coloraxis",
                hovertemplate="row %{y}, col %{x}: %{z:.1f} µm<extra></extra>",
            ),
            row=1,
            col=s + 1,
        )
    fig.update_xaxes(title_text="column (e1)")
    fig.update_yaxes(title_text="row (e2)")
    fig.update_layout(
        title="Residual RMSE per marker (µm)", coloraxis={"colorscale": "Viridis"}, template="plotly_white"
    )
    return fig


def steps_figure(steps: list[dict[str, Any]], floor: float) -> go.Figure:
    """Held-out RMSE of the model after each greedy addition, with the noise floor."""
    x = [s["step"] for s in steps]
    y = [s["heldout_rmse"] * UM for s in steps]
    text = [s["added"] or "model" for s in steps]
    fig = go.Figure(
        go.Scatter(x=x, y=y, mode="lines+markers+text", text=text, textposition="top right", name="held-out RMSE")
    )
    fig.add_hline(y=floor * UM, line_dash="dash", line_color="grey", annotation_text="noise floor")
    fig.update_layout(
        title="Held-out RMSE by step",
        xaxis_title="step (effects added)",
        yaxis_title="RMSE (µm)",
        yaxis_rangemode="tozero",
        xaxis_dtick=1,
        template="plotly_white",
    )
    return fig


def _arrows(xy: np.ndarray, uv: np.ndarray) -> tuple[list[float | None], list[float | None]]:
    """Line segments (with None breaks) from each marker along its (scaled) shear."""
    ends = xy + uv
    xs = np.stack([xy[:, 0], ends[:, 0], np.full(len(xy), np.nan)], axis=1).ravel()
    ys = np.stack([xy[:, 1], ends[:, 1], np.full(len(xy), np.nan)], axis=1).ravel()
    return [None if np.isnan(v) else float(v) for v in xs], [None if np.isnan(v) else float(v) for v in ys]


def quiver_figure(measured: np.ndarray, replayed: np.ndarray, title: str) -> go.Figure:
    """Measured, replayed and residual shear (u_x, u_y) of one frame (2, 63, 3) on both pads, in mm."""
    xy = marker_grid() * 1e3
    fields = {"measured": measured[..., :2], "replayed": replayed[..., :2], "residual": (measured - replayed)[..., :2]}
    peak = max(float(np.abs(f).max()) for f in fields.values())
    scale = 1.5 / peak if peak > 0 else 1.0  # the longest arrow spans 0.75 pitch
    colors = {"measured": "#1f77b4", "replayed": "#ff7f0e", "residual": "#d62728"}
    fig = make_subplots(rows=1, cols=PADS, subplot_titles=[f"pad {s}" for s in range(PADS)])
    for s in range(PADS):
        fig.add_trace(
            go.Scatter(
                x=xy[:, 0],
                y=xy[:, 1],
                mode="markers",
                marker={"size": 3, "color": "black"},
                showlegend=False,
                hoverinfo="skip",
            ),
            row=1,
            col=s + 1,
        )
        for name, f in fields.items():
            xs, ys = _arrows(xy, f[s] * scale)
            fig.add_trace(
                go.Scatter(
                    x=xs,
                    y=ys,
                    mode="lines",
                    line={"color": colors[name]},
                    name=name,
                    legendgroup=name,
                    showlegend=s == 0,
                ),
                row=1,
                col=s + 1,
            )
    fig.update_xaxes(title_text="e1 (mm)", scaleanchor="y")
    fig.update_yaxes(title_text="e2 (mm)")
    fig.update_layout(title=f"{title} (arrows scaled: longest = {peak * UM:.0f} µm)", template="plotly_white")
    return fig
