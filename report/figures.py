"""Figures of the evaluation and of training (paper Fig. 5): torque check, 3-D contact view, loss curves.

- `torque_figure`: predicted against reference torque per variant, the Pearson r in the legend.
- `contact_view`: one frame in 3-D, prediction | ground truth side by side; tool points coloured by
  c on a fixed [0, 1] scale, cones for forces, equal aspect.
- `curves_figure`: training / validation loss per variant, stage 2 continuing after stage 1.
- `history_figure`: `scf diagnose history`'s held-out RMSE per commit or experiment.
- `rollout_figure`: closed-loop trials of several policies: the tool's working end in a task's plane, the
  surface's normal force over time and, per policy, the cloud it was fed at a few steps (the SCField on the tool).
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.subplots import make_subplots

from learning.metrics import torque_correlation

#: forces below this magnitude (N) get no cone: 5 mN, the direction-loss threshold (docs/design.md, losses)
FORCE_THRESHOLD = 0.005
#: the fixed colour scale of the contact probability c in [0, 1]
PROB_COLORSCALE = "Viridis"
FORCE_COLOR = "crimson"
#: a force arrow's cone head, as a fraction of the arrow's length
HEAD_FRACTION = 0.3
TEMPLATE = "plotly_white"
_COMPONENTS = ("x", "y", "z")
_SYMBOLS = ("circle", "square", "diamond")


def _fmt_r(r: float) -> str:
    return "r = n/a" if not math.isfinite(r) else f"r = {r:.3f}"


def torque_figure(series: Mapping[str, tuple[np.ndarray, np.ndarray]], title: str | None = None) -> go.Figure:
    """Predicted (y) against reference (x) torque, one trace per variant, every component of every frame
    a marker (x ○, y □, z ◇); the legend gives each variant's Pearson r; a dashed y = x line."""
    fig = go.Figure()
    lo, hi = math.inf, -math.inf
    for variant, (pred, ref) in series.items():
        p = np.asarray(pred, dtype=np.float64).reshape(-1, 3)
        r = np.asarray(ref, dtype=np.float64).reshape(-1, 3)
        if p.shape != r.shape:
            raise ValueError(f"{variant}: pred {p.shape} and ref {r.shape} differ in shape")
        corr = torque_correlation(p, r)
        frames = np.repeat(np.arange(len(p)), 3)
        comps = np.tile(np.arange(3), len(p))
        finite = np.concatenate([p.ravel(), r.ravel()])
        finite = finite[np.isfinite(finite)]
        if finite.size:
            lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
        fig.add_trace(
            go.Scatter(
                x=r.ravel(),
                y=p.ravel(),
                mode="markers",
                name=f"{variant} ({_fmt_r(corr)})",
                marker={"symbol": [_SYMBOLS[c] for c in comps], "size": 6, "opacity": 0.7},
                customdata=np.stack([frames, comps], axis=1),
                text=[f"τ_{_COMPONENTS[c]}" for c in comps],
                hovertemplate="frame %{customdata[0]} %{text}<br>ref %{x:.4g} N·m<br>pred %{y:.4g} N·m"
                "<extra>" + html.escape(str(variant)) + "</extra>",
            )
        )
    if math.isfinite(lo) and math.isfinite(hi):
        pad = 0.05 * (hi - lo) if hi > lo else 1e-3
        fig.add_trace(
            go.Scatter(
                x=[lo - pad, hi + pad],
                y=[lo - pad, hi + pad],
                mode="lines",
                name="y = x",
                line={"dash": "dash", "color": "grey", "width": 1},
                hoverinfo="skip",
            )
        )
    fig.update_layout(
        title=title or "Torque from predicted forces vs tactile reference wrench",
        xaxis_title="reference torque τ_tac (N·m, in G)",
        yaxis_title="torque of predicted forces (N·m, in G)",
        template=TEMPLATE,
        height=520,
        legend={"title": {"text": "variant (Pearson r)"}},
    )
    fig.update_yaxes(scaleanchor="x", scaleratio=1)
    return fig


def _force_traces(points: np.ndarray, force: np.ndarray, scale: float, threshold: float) -> list:
    """An arrow per force above threshold: a line shaft from the point (the force acts there) to
    point + scale f, and a go.Cone head at the tip, HEAD_FRACTION of the arrow long. Empty when none."""
    mag = np.linalg.norm(force, axis=1)
    keep = np.isfinite(mag) & (mag > threshold)
    if not keep.any() or scale <= 0.0:
        return []
    p, f, m = points[keep], force[keep], mag[keep]
    tip = p + f * scale  # metres of arrow per newton, the same scale on both sides
    head = (tip - p) * HEAD_FRACTION
    shaft = np.full((3 * len(p), 3), np.nan)
    shaft[0::3], shaft[1::3] = p, tip
    shaft = shaft.astype(object)
    shaft[2::3] = None  # plotly breaks the line at None
    hover = (
        "f = (%{customdata[0]:.3g}, %{customdata[1]:.3g}, %{customdata[2]:.3g}) N"
        "<br>|f| = %{customdata[3]:.3g} N<extra>force</extra>"
    )
    cd = np.concatenate([f, m[:, None]], axis=1)
    return [
        go.Scatter3d(
            x=shaft[:, 0].tolist(),
            y=shaft[:, 1].tolist(),
            z=shaft[:, 2].tolist(),
            mode="lines",
            line={"color": FORCE_COLOR, "width": 4},
            hoverinfo="skip",
            name="force",
            showlegend=False,
        ),
        go.Cone(
            x=tip[:, 0],
            y=tip[:, 1],
            z=tip[:, 2],
            u=head[:, 0],
            v=head[:, 1],
            w=head[:, 2],
            sizemode="raw",
            sizeref=1.0,
            anchor="tip",
            colorscale=[[0.0, FORCE_COLOR], [1.0, FORCE_COLOR]],
            showscale=False,
            customdata=cd,
            hovertemplate=hover,
            name="force",
            showlegend=False,
        ),
    ]


def _shared_axes(pts: np.ndarray, tips: list[np.ndarray]) -> dict[str, Any]:
    """One frame for both scenes: the same ranges (points and arrow tips of both sides), equal aspect."""
    allp = np.concatenate([pts, *tips]) if len(pts) else np.zeros((1, 3))
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = (allp.min(axis=0), allp.max(axis=0)) if len(allp) else (np.zeros(3), np.ones(3))
    span = float((hi - lo).max()) or 1.0
    lo, hi = lo - 0.05 * span, hi + 0.05 * span
    ratio = (hi - lo) / float((hi - lo).max())
    axes: dict[str, Any] = {"aspectmode": "manual", "aspectratio": dict(zip("xyz", ratio.tolist(), strict=True))}
    for k, name in enumerate("xyz"):
        axes[f"{name}axis"] = {"range": [float(lo[k]), float(hi[k])], "title": {"text": f"{name} (m)"}}
    return axes


def contact_view(
    points: np.ndarray,
    prob_pred: np.ndarray,
    force_pred: np.ndarray,
    prob_gt: np.ndarray,
    force_gt: np.ndarray,
    title: str,
    force_threshold: float = FORCE_THRESHOLD,
    arrow_fraction: float = 0.2,
) -> go.Figure:
    """Prediction | ground truth of one frame: points (P, 3) coloured by c (P,) on [0, 1], a cone per force
    (P, 3) above force_threshold (N), drawn with the same metres-per-newton on both sides (the largest
    force spans arrow_fraction of the cloud's extent), equal aspect."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    sides = []
    for name, prob, force in (("prediction", prob_pred, force_pred), ("ground truth", prob_gt, force_gt)):
        c = np.asarray(prob, dtype=np.float64).reshape(-1)
        f = np.asarray(force, dtype=np.float64).reshape(-1, 3)
        if len(c) != len(pts) or len(f) != len(pts):
            raise ValueError(f"{name}: c {c.shape} and force {f.shape} must match the {len(pts)} points")
        sides.append((name, c, f))
    mags = np.concatenate([np.linalg.norm(f, axis=1) for _, _, f in sides])
    mags = mags[np.isfinite(mags)]
    fmax = float(mags.max()) if mags.size else 0.0
    extent = float(np.ptp(pts, axis=0).max()) if len(pts) else 0.0
    scale = arrow_fraction * (extent if extent > 0 else 1.0) / fmax if fmax > 0 else 0.0

    fig = make_subplots(
        rows=1,
        cols=2,
        specs=[[{"type": "scene"}, {"type": "scene"}]],
        subplot_titles=("prediction", "ground truth"),
        horizontal_spacing=0.02,
    )
    tips = []
    for col, (name, c, f) in enumerate(sides, start=1):
        fig.add_trace(
            go.Scatter3d(
                x=pts[:, 0],
                y=pts[:, 1],
                z=pts[:, 2],
                mode="markers",
                name=f"c ({name})",
                marker={
                    "size": 3,
                    "color": c,
                    "cmin": 0.0,
                    "cmax": 1.0,
                    "colorscale": PROB_COLORSCALE,
                    "showscale": col == 1,
                    "colorbar": {"title": {"text": "c"}, "x": 1.0, "len": 0.8},
                },
                customdata=c,
                hovertemplate="c = %{customdata:.3f}<extra>" + name + "</extra>",
                showlegend=False,
            ),
            row=1,
            col=col,
        )
        for trace in _force_traces(pts, f, scale, force_threshold):
            fig.add_trace(trace, row=1, col=col)
        tips.append(pts + np.nan_to_num(f) * scale * (np.linalg.norm(f, axis=1) > force_threshold)[:, None])
    axes = _shared_axes(pts, tips)
    fig.update_layout(
        title=title,
        template=TEMPLATE,
        height=560,
        showlegend=False,
        scene=axes,
        scene2=axes,
        margin={"l": 0, "r": 0, "t": 60, "b": 0},
    )
    return fig


def _loss(v: object) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x if math.isfinite(x) else float("nan")


def curves_figure(curves: Mapping[str, Sequence[Mapping[str, object]]], title: str | None = None) -> go.Figure:
    """Loss per epoch, one colour per variant: train solid, validation dashed. Records are dicts
    (epoch, stage, train_loss, val_loss); stages run in order of first appearance, each later stage
    continuing the epoch axis where the previous one ended (stage 2 fine-tunes stage 1), with a dotted
    line at the boundary. NaN / missing validation losses leave gaps."""
    fig = go.Figure()
    colors = list(pio.templates[TEMPLATE].layout.colorway or ()) or ["#636efa", "#EF553B", "#00cc96", "#ab63fa"]
    boundaries: set[float] = set()
    for k, (variant, records) in enumerate(curves.items()):
        stages: list[object] = []
        for rec in records:
            if rec.get("stage") not in stages:
                stages.append(rec.get("stage"))
        offset, xs, tr, va, st = 0.0, [], [], [], []
        for stage in stages:
            recs = sorted((r for r in records if r.get("stage") == stage), key=lambda r: float(r.get("epoch", 0)))
            if offset:
                boundaries.add(offset - 0.5)
            last = offset
            for r in recs:
                x = offset + float(r.get("epoch", 0))
                xs.append(x)
                tr.append(_loss(r.get("train_loss")))
                va.append(_loss(r.get("val_loss")))
                st.append(str(stage))
                last = x
            offset = last + 1.0
        color = colors[k % len(colors)]
        common = {"x": xs, "legendgroup": str(variant), "customdata": st, "mode": "lines+markers"}
        extra = "<extra>" + html.escape(str(variant)) + "</extra>"
        fig.add_trace(
            go.Scatter(
                y=tr,
                name=f"{variant} train",
                line={"color": color},
                hovertemplate="stage %{customdata}<br>step %{x}<br>train %{y:.4g}" + extra,
                **common,
            )
        )
        if any(math.isfinite(v) for v in va):
            fig.add_trace(
                go.Scatter(
                    y=va,
                    name=f"{variant} val",
                    line={"color": color, "dash": "dash"},
                    hovertemplate="stage %{customdata}<br>step %{x}<br>val %{y:.4g}" + extra,
                    **common,
                )
            )
    for b in sorted(boundaries):
        fig.add_vline(x=b, line={"dash": "dot", "color": "grey", "width": 1})
    fig.update_layout(
        title=title or "Training curves",
        xaxis_title="epoch (stages concatenated)",
        yaxis_title="loss",
        template=TEMPLATE,
        height=480,
    )
    return fig


def history_figure(entries: Sequence[Any]) -> go.Figure:
    """Held-out RMSE per entry of `commands.history` (newest first; drawn oldest left) with each entry's noise floor."""
    rows = entries[::-1]
    x = [f"{e.rev or 'ws'}: {'+'.join(e.model) or 'base'}" for e in rows]
    fig = go.Figure(
        [
            go.Scatter(x=x, y=[e.heldout_rmse * 1e6 for e in rows], mode="lines+markers", name="held-out RMSE"),
            go.Scatter(
                x=x,
                y=[e.noise_floor * 1e6 for e in rows],
                mode="lines",
                name="noise floor",
                line={"dash": "dash", "color": "grey"},
            ),
        ]
    )
    fig.update_layout(
        title="Diagnose history", yaxis_title="RMSE (µm)", yaxis_rangemode="tozero", template="plotly_white"
    )
    return fig


def loop_figure(rows: Sequence[dict[str, Any]]) -> go.Figure:
    """The diagnose loop per step (commands.loop.step_table rows): held-out marker RMSE (left axis, µm) and
    the real-split contact F1 of sim-only and aligned with their intervals (right axis)."""
    x = [r["step"] for r in rows]
    fig = go.Figure(
        [
            go.Bar(
                x=x,
                y=[r["rmse"]["model"] * 1e6 for r in rows],
                text=[f"{r['rmse']['model'] / r['rmse']['noise_floor']:.1f}× floor" for r in rows],
                textposition="outside",
                name="held-out marker RMSE (µm; × the noise floor above each bar)",
                marker_color="lightgrey",
                yaxis="y",
            ),
            go.Scatter(
                x=x,
                y=[r["rmse"]["noise_floor"] * 1e6 for r in rows],
                mode="lines",
                name="noise floor (µm)",
                line={"dash": "dash", "color": "grey"},
                yaxis="y",
            ),
        ]
    )
    for split, dash in (("real_scraper", "solid"), ("real_crayon", "dot")):
        for variant in ("sim-only", "aligned"):
            got = [r[split][variant] for r in rows if split in r]
            if len(got) != len(rows):
                continue
            fig.add_trace(
                go.Scatter(
                    x=x,
                    y=[g["f1"] for g in got],
                    mode="lines+markers",
                    name=f"{variant} F1, {split}",
                    yaxis="y2",
                    line={"dash": dash},
                    error_y={
                        "type": "data",
                        "symmetric": False,
                        "array": [g["f1_ci"][1] - g["f1"] for g in got],
                        "arrayminus": [g["f1"] - g["f1_ci"][0] for g in got],
                    },
                )
            )
    fig.update_layout(
        title="The diagnose loop: marker RMSE and contact F1 per step",
        template="plotly_white",
        yaxis={"title": "RMSE (µm)", "rangemode": "tozero"},
        yaxis2={"title": "contact F1 (95 % interval)", "overlaying": "y", "side": "right", "range": [0, 1]},
        legend={"orientation": "h", "y": -0.2},
    )
    return fig


#: the plane a task's path is drawn in (world axes, cm): scraping and peeling seen from the side along the stroke,
#: drawing from above (the cross lies in the table's plane)
ROLLOUT_PLANES = {"scrape": (1, 2), "draw": (0, 1), "peel": (1, 2)}
#: the side view of a task's SCField panels (world axes, cm): the tool against the surface it touches
FIELD_PLANES = {"scrape": (1, 2), "draw": (0, 2), "peel": (1, 2)}
SURFACE_COLOR = "lightgrey"
PAD_COLOR = "dimgrey"
#: a tool point's marker size (px) without force and at the largest force the figure's frames show
FIELD_SIZES = (3.0, 12.0)
#: px: the path and force row, each row of frames below it, the gap between rows (an axis title and a panel's title)
ROLLOUT_HEIGHT, FIELD_ROW_HEIGHT, FIELD_GAP = 380, 260, 90


def _policy_lines(names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Each policy's line: a colour of the template's per trained policy, the expert thin grey and dotted."""
    colors = list(pio.templates[TEMPLATE].layout.colorway or ()) or ["#636efa", "#EF553B"]
    lines, k = {}, 0
    for name in names:
        if name == "expert":
            lines[name] = {"color": "grey", "width": 1, "dash": "dot"}
        else:
            lines[name] = {"color": colors[k % len(colors)], "width": 2}
            k += 1
    return lines


def _field_layout(task: str, frames: Mapping[str, Sequence[Mapping[str, Any]]]) -> tuple[int, list, list[str]]:
    """(frames per row F, make_subplots specs, subplot titles): the path and the force over F columns each on top,
    then a row per policy of its frames, two columns each (a row with fewer frames leaves its last ones empty)."""
    n = max(len(f) for f in frames.values())
    h, v = ROLLOUT_PLANES[task]
    specs: list = [[{"colspan": n}, *[None] * (n - 1), {"colspan": n}, *[None] * (n - 1)]]
    titles = [f"the tool's path ({'xyz'[h]}–{'xyz'[v]}, cm)", "normal force (N)"]
    for name, rows in frames.items():
        specs.append([c for k in range(n) for c in (({"colspan": 2}, None) if k < len(rows) else (None, None))])
        titles += [f"{name}, step {r['step']} ({r['t']:.2f} s)" for r in rows]
    return n, specs, titles


def _field_panel(
    fig: go.Figure,
    task: str,
    frame: Mapping[str, Any],
    where: tuple[int, int],
    color: str,
    fmax: float,
    legend: bool,
    colorbar: bool,
) -> None:
    """One recorded cloud in the task's side view (cm): the surface's points grey, the pads' markers dark grey,
    the tool's points coloured by contact probability on [0, 1] and sized by force magnitude where the policy saw
    a field (drawn in order of probability, so contact lies on top), else in the policy's colour."""
    h, v = FIELD_PLANES[task]
    xyz = frame["xyz"] * 100.0
    n_tool, n_surface, _ = frame["kind"]
    tool, surface, pads = xyz[:n_tool], xyz[n_tool : n_tool + n_surface], xyz[n_tool + n_surface :]
    row, col = where
    for pts, name, shade in ((surface, "surface points", SURFACE_COLOR), (pads, "pad markers", PAD_COLOR)):
        fig.add_trace(
            go.Scatter(
                x=pts[:, h],
                y=pts[:, v],
                mode="markers",
                name=name,
                legendgroup=name,
                showlegend=legend,
                marker={"size": 3, "color": shade},
                hoverinfo="skip",
            ),
            row=row,
            col=col,
        )
    prob, force = frame["prob"], frame["force"]
    if prob is None:
        marker: dict[str, Any] = {"size": FIELD_SIZES[0], "color": color}
        order, hover, custom = np.arange(n_tool), "%{x:.2f}, %{y:.2f} cm<extra>tool</extra>", None
    else:
        f = np.zeros(n_tool) if force is None else force
        order = np.argsort(prob, kind="stable")
        lo, hi = FIELD_SIZES
        marker = {
            "size": lo + (hi - lo) * np.minimum(f[order] / fmax, 1.0),
            "color": prob[order],
            "cmin": 0.0,
            "cmax": 1.0,
            "colorscale": PROB_COLORSCALE,
            "showscale": colorbar,
            "colorbar": {"title": {"text": "c (size: |f|)"}, "len": 0.3, "y": 0.0, "yanchor": "bottom"},
        }
        custom = np.stack([prob[order], f[order]], axis=1)
        hover = "c = %{customdata[0]:.3f}<br>|f| = %{customdata[1]:.3f} N<extra>tool</extra>"
    fig.add_trace(
        go.Scatter(
            x=tool[order, h],
            y=tool[order, v],
            mode="markers",
            name="tool points",
            showlegend=False,
            marker=marker,
            customdata=custom,
            hovertemplate=hover,
        ),
        row=row,
        col=col,
    )
    names = "xyz"
    fig.update_xaxes(title_text=f"{names[h]} (cm)", row=row, col=col)
    axis = fig.get_subplot(row, col).yaxis.anchor  # equal aspect: the tool keeps its shape
    fig.update_yaxes(title_text=f"{names[v]} (cm)", scaleanchor=axis, scaleratio=1, row=row, col=col)


def rollout_figure(
    task: str,
    traces: Mapping[str, Mapping[str, Sequence[Any]]],
    title: str | None = None,
    frames: Mapping[str, Sequence[Mapping[str, Any]]] | None = None,
) -> go.Figure:
    """Policies' trials side by side: left the working end's path (trials.json's trace "path", m) in the task's
    plane, right the surface's normal force ("force", N) against time ("t", s); one colour per policy, the expert
    (when given) thin grey and dotted, the reference line it bounds. `frames`: per policy the clouds it was fed
    at a few steps (learning.policy.frames.frame_arrays of trials.json's `frames`), a row of side views below,
    each step's time dotted on the force panel."""
    if task not in ROLLOUT_PLANES:
        raise ValueError(f"rollout_figure: task: expected one of {sorted(ROLLOUT_PLANES)}, found {task!r}")
    h, v = ROLLOUT_PLANES[task]
    names = "xyz"
    frames = {name: rows for name, rows in (frames or {}).items() if rows}
    if frames:
        n, specs, titles = _field_layout(task, frames)
        fig = make_subplots(
            rows=len(specs),
            cols=2 * n,
            specs=specs,
            subplot_titles=titles,
            row_heights=[1.4, *[1.0] * len(frames)],
            horizontal_spacing=0.05,
            vertical_spacing=FIELD_GAP / (ROLLOUT_HEIGHT + FIELD_ROW_HEIGHT * len(frames)),
        )
    else:
        n = 1
        fig = make_subplots(
            rows=1,
            cols=2,
            subplot_titles=(f"the tool's path ({names[h]}–{names[v]}, cm)", "normal force (N)"),
            horizontal_spacing=0.1,
        )
    lines = _policy_lines(list(traces))
    for name, tr in traces.items():
        path = np.asarray(tr["path"], dtype=np.float64).reshape(-1, 3) * 100.0
        line = lines[name]
        extra = "<extra>" + html.escape(str(name)) + "</extra>"
        fig.add_trace(
            go.Scatter(
                x=path[:, h],
                y=path[:, v],
                mode="lines",
                name=str(name),
                legendgroup=str(name),
                line=line,
                hovertemplate=f"{names[h]} %{{x:.2f}} cm<br>{names[v]} %{{y:.2f}} cm" + extra,
            ),
            row=1,
            col=1,
        )
        fig.add_trace(
            go.Scatter(
                x=list(tr["t"]),
                y=list(tr["force"]),
                mode="lines",
                name=str(name),
                legendgroup=str(name),
                showlegend=False,
                line=line,
                hovertemplate="t %{x:.2f} s<br>%{y:.3f} N" + extra,
            ),
            row=1,
            col=n + 1,
        )
    fig.update_xaxes(title_text=f"{names[h]} (cm)", row=1, col=1)
    fig.update_yaxes(title_text=f"{names[v]} (cm)", row=1, col=1)
    if task == "draw":  # a top view: the cross's arms keep their lengths
        fig.update_yaxes(scaleanchor="x", scaleratio=1, row=1, col=1)
    fig.update_xaxes(title_text="t (s)", row=1, col=n + 1)
    fig.update_yaxes(title_text="N", row=1, col=n + 1)
    height = ROLLOUT_HEIGHT
    if frames:
        _field_rows(fig, task, frames, lines, n)
        height += FIELD_ROW_HEIGHT * len(frames)
    fig.update_layout(template=TEMPLATE, title=title, height=height, margin={"t": 70, "b": 40})
    return fig


def _field_rows(
    fig: go.Figure,
    task: str,
    frames: Mapping[str, Sequence[Mapping[str, Any]]],
    lines: Mapping[str, Mapping[str, Any]],
    n: int,
) -> None:
    """The frames' rows below the path and the force (their layout: _field_layout), one force scale for all, and
    each recorded step's time dotted on the force panel."""
    forces = [r["force"] for rows in frames.values() for r in rows if r["force"] is not None and len(r["force"])]
    fmax = max([FORCE_THRESHOLD, *(float(f.max()) for f in forces)])
    legend, colorbar = True, True  # the surface's and pads' key once, the scale of c once
    for k, (name, rows) in enumerate(frames.items()):
        color = lines.get(name, {}).get("color", "grey")
        for j, r in enumerate(rows):
            field = r["prob"] is not None
            _field_panel(fig, task, r, (k + 2, 2 * j + 1), color, fmax, legend, colorbar and field)
            legend, colorbar = False, colorbar and not field
    for t in sorted({float(r["t"]) for rows in frames.values() for r in rows}):
        fig.add_vline(x=t, line={"dash": "dot", "color": "grey", "width": 1}, row=1, col=n + 1)
