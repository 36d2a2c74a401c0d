"""The presentation layer (DESIGN 7, seed Fig. 5): torque check, figures and one offline HTML report.

Pure: numpy arrays in, plotly figures and HTML strings out; no zarr, no params, no CLI (the report
stage gathers the data and writes the files).

- `torque_from_forces`: the torque the point forces exert about the gripper origin, in the gripper
  frame G — the torque rows of `physics.socp.grasp_matrix` applied to the forces, so it compares with
  the tactile reference wrench's torque rows (`wrench_tac[:, 3:]`).
- `torque_figure` / `torque_correlation`: the seed's Fig. 5 bottom right — predicted against
  reference torque per variant, the Pearson r in the legend.
- `contact_view`: one frame in 3-D, prediction | ground truth side by side; tool points coloured by
  c on a fixed [0, 1] scale, cones for forces, equal aspect.
- `curves_figure`: training / validation loss per variant, stage 2 continuing after stage 1.
- `figure_div` / `standalone_html` / `render_report`: HTML. Every page embeds plotly.js inline once
  and references no external URL, so it works offline; div ids derive from the figure's content, so
  the same figures give the same bytes.
- `eval_table` / `threshold_notes`: the evaluate stage's markdown table of one split (value [interval]
  per metric, then the paired differences to the reference with their interval and p), and the lines
  naming each variant's f1_cal threshold; whatever is not finite (a metric with nothing to score, a
  model without a probability head) reads "n/a".
"""

from __future__ import annotations

import hashlib
import html
import math
import re
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.subplots import make_subplots

from physics.rotations import quat_to_matrix

#: forces below this magnitude (N) get no cone: 5 mN, the direction-loss threshold of DESIGN 7
FORCE_THRESHOLD = 0.005
#: plotly config for every figure: no "Produced with Plotly" link (an external href) in the modebar
PLOTLY_CONFIG = {"displaylogo": False, "responsive": True}
#: the fixed colour scale of the contact probability c in [0, 1]
PROB_COLORSCALE = "Viridis"
FORCE_COLOR = "crimson"
#: a force arrow's cone head, as a fraction of the arrow's length
HEAD_FRACTION = 0.3
TEMPLATE = "plotly_white"
_COMPONENTS = ("x", "y", "z")
_SYMBOLS = ("circle", "square", "diamond")

# ---------------------------------------------------------------------------------------------
# Torque
# ---------------------------------------------------------------------------------------------


def torque_from_forces(points_world: np.ndarray, forces: np.ndarray, hand_pose: np.ndarray) -> np.ndarray:
    """Torque (F, 3) about the gripper origin in G of world-frame forces (F, P, 3) at world points (F, P, 3).

    hand_pose (F, 7) is the gripper pose in the world, position then quaternion xyzw. The result is
    sum_i r_i x f_i with r_i = R^T (p_i - t) and f_i rotated into G (R^T f_i), i.e. R^T sum (p_i - t) x f_i:
    exactly rows 3:6 of `physics.socp.grasp_matrix(points, pose) @ forces.ravel()`, the convention of
    the tactile reference wrench. A single frame ((P, 3), (P, 3), (7,)) gives (3,).
    """
    pts = np.asarray(points_world, dtype=np.float64)
    f = np.asarray(forces, dtype=np.float64)
    pose = np.asarray(hand_pose, dtype=np.float64)
    single = pose.ndim == 1
    if single:
        pts, f, pose = pts[None], f[None], pose[None]
    if pts.shape != f.shape or pts.ndim != 3 or pts.shape[-1] != 3:
        raise ValueError(f"points {pts.shape} and forces {f.shape} must both be (F, P, 3)")
    if pose.shape != (len(pts), 7):
        raise ValueError(f"hand_pose {pose.shape} must be ({len(pts)}, 7)")
    rot = quat_to_matrix(pose[:, 3:7])  # (F, 3, 3), G → world
    tau_world = np.cross(pts - pose[:, None, :3], f).sum(axis=1)  # (F, 3)
    tau = np.einsum("fji,fj->fi", rot, tau_world)  # R^T tau
    return tau[0] if single else tau


def torque_correlation(pred: np.ndarray, ref: np.ndarray) -> float:
    """Pearson r between predicted and reference torques, all components of all frames pooled.

    Frames where either side is non-finite are dropped; NaN when fewer than two values remain or
    either side is constant (no correlation to speak of).
    """
    p = np.asarray(pred, dtype=np.float64).ravel()
    r = np.asarray(ref, dtype=np.float64).ravel()
    if p.shape != r.shape:
        raise ValueError(f"pred {np.shape(pred)} and ref {np.shape(ref)} differ in shape")
    ok = np.isfinite(p) & np.isfinite(r)
    p, r = p[ok], r[ok]
    if len(p) < 2:
        return float("nan")
    dp, dr = p - p.mean(), r - r.mean()
    den = math.sqrt(float(dp @ dp) * float(dr @ dr))
    if not den > 0.0:
        return float("nan")
    return float(np.clip((dp @ dr) / den, -1.0, 1.0))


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
                x=[lo - pad, hi + pad], y=[lo - pad, hi + pad], mode="lines", name="y = x",
                line={"dash": "dash", "color": "grey", "width": 1}, hoverinfo="skip",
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


# ---------------------------------------------------------------------------------------------
# 3-D contact view
# ---------------------------------------------------------------------------------------------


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
            x=shaft[:, 0].tolist(), y=shaft[:, 1].tolist(), z=shaft[:, 2].tolist(), mode="lines",
            line={"color": FORCE_COLOR, "width": 4}, hoverinfo="skip", name="force", showlegend=False,
        ),
        go.Cone(
            x=tip[:, 0], y=tip[:, 1], z=tip[:, 2], u=head[:, 0], v=head[:, 1], w=head[:, 2],
            sizemode="raw", sizeref=1.0, anchor="tip",
            colorscale=[[0.0, FORCE_COLOR], [1.0, FORCE_COLOR]], showscale=False,
            customdata=cd, hovertemplate=hover, name="force", showlegend=False,
        ),
    ]  # fmt: skip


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
        rows=1, cols=2, specs=[[{"type": "scene"}, {"type": "scene"}]],
        subplot_titles=("prediction", "ground truth"), horizontal_spacing=0.02,
    )  # fmt: skip
    tips = []
    for col, (name, c, f) in enumerate(sides, start=1):
        fig.add_trace(
            go.Scatter3d(
                x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="markers", name=f"c ({name})",
                marker={
                    "size": 3, "color": c, "cmin": 0.0, "cmax": 1.0, "colorscale": PROB_COLORSCALE,
                    "showscale": col == 1, "colorbar": {"title": {"text": "c"}, "x": 1.0, "len": 0.8},
                },
                customdata=c,
                hovertemplate="c = %{customdata:.3f}<extra>" + name + "</extra>",
                showlegend=False,
            ),
            row=1, col=col,
        )  # fmt: skip
        for trace in _force_traces(pts, f, scale, force_threshold):
            fig.add_trace(trace, row=1, col=col)
        tips.append(pts + np.nan_to_num(f) * scale * (np.linalg.norm(f, axis=1) > force_threshold)[:, None])
    # one frame for both scenes: the same ranges (points and arrow tips of both sides), equal aspect
    allp = np.concatenate([pts, *tips]) if len(pts) else np.zeros((1, 3))
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = (allp.min(axis=0), allp.max(axis=0)) if len(allp) else (np.zeros(3), np.ones(3))
    span = float((hi - lo).max()) or 1.0
    lo, hi = lo - 0.05 * span, hi + 0.05 * span
    ratio = (hi - lo) / float((hi - lo).max())
    axes = {"aspectmode": "manual", "aspectratio": dict(zip("xyz", ratio.tolist()))}
    for k, name in enumerate("xyz"):
        axes[f"{name}axis"] = {"range": [float(lo[k]), float(hi[k])], "title": {"text": f"{name} (m)"}}
    fig.update_layout(
        title=title, template=TEMPLATE, height=560, showlegend=False, scene=axes, scene2=axes,
        margin={"l": 0, "r": 0, "t": 60, "b": 0},
    )  # fmt: skip
    return fig


# ---------------------------------------------------------------------------------------------
# Training curves
# ---------------------------------------------------------------------------------------------


def _loss(v: object) -> float:
    try:
        x = float(v)  # type: ignore[arg-type]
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
                y=tr, name=f"{variant} train", line={"color": color},
                hovertemplate="stage %{customdata}<br>step %{x}<br>train %{y:.4g}" + extra,
                **common,
            )
        )  # fmt: skip
        if any(math.isfinite(v) for v in va):
            fig.add_trace(
                go.Scatter(
                    y=va, name=f"{variant} val", line={"color": color, "dash": "dash"},
                    hovertemplate="stage %{customdata}<br>step %{x}<br>val %{y:.4g}" + extra,
                    **common,
                )
            )  # fmt: skip
    for b in sorted(boundaries):
        fig.add_vline(x=b, line={"dash": "dot", "color": "grey", "width": 1})
    fig.update_layout(
        title=title or "Training curves", xaxis_title="epoch (stages concatenated)", yaxis_title="loss",
        template=TEMPLATE, height=480,
    )  # fmt: skip
    return fig


# ---------------------------------------------------------------------------------------------
# Evaluation tables (markdown)
# ---------------------------------------------------------------------------------------------

NA = "n/a"


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def fmt_number(x: float | None, sign: bool = False) -> str:
    """Three decimals, or three significant digits below 0.01 (force MSEs in N^2 are ~1e-4), a sign
    when asked; n/a when missing or not finite."""
    if not _finite(x):
        return NA
    small = x != 0 and abs(x) < 0.01  # type: ignore[arg-type, operator]
    return f"{x:{'+' if sign else ''}.{'3g' if small else '3f'}}"


def fmt_interval(value: float | None, lo: float | None, hi: float | None, sign: bool = False) -> str:
    """value [lo, hi]; n/a when the value is."""
    if not _finite(value):
        return NA
    return f"{fmt_number(value, sign)} [{fmt_number(lo, sign)}, {fmt_number(hi, sign)}]"


def fmt_p(p: float | None, draws: int) -> str:
    """p = 0.123; a p of 0 (no draw crossed zero) is below the bootstrap's resolution: p < 1 / draws."""
    if not _finite(p):
        return f"p {NA}"
    return f"p < {1 / draws:.2g}" if p == 0 else f"p = {p:.3f}"


#: marks a variant whose f1_cal fell back to 0.5 (no calibrated threshold in its config.json)
FALLBACK_MARK = "†"


def threshold_notes(thresholds: Mapping[str, tuple[float | None, bool]]) -> tuple[str, dict[str, str], list[str]]:
    """From {variant: (f1_cal threshold or None, calibrated)}: the header line naming each variant's threshold,
    the row labels that mark a fallback to 0.5 (for `eval_table`), and the footnotes explaining the marks."""

    def entry(v: str, t: float | None, calibrated: bool) -> str:
        if t is None:
            return f"{v} {NA} (no probability head)"
        return f"{v} {fmt_number(t)}" + ("" if calibrated else f" {FALLBACK_MARK}")

    header = "Decision threshold of f1_cal per variant: " + ", ".join(entry(v, *tc) for v, tc in thresholds.items()) + "."
    fallback = [v for v, (t, calibrated) in thresholds.items() if t is not None and not calibrated]
    no_head = [v for v, (t, _) in thresholds.items() if t is None]
    notes = []
    if fallback:
        notes.append(f"{FALLBACK_MARK} no `threshold` in the model's config.json (a model trained before"
                     " calibration): f1_cal at the fallback 0.5, the same as f1.")
    if no_head:
        notes.append(f"{NA} for {', '.join(no_head)}: no probability head is trained, so no F1 is scored.")
    return header, {v: f"{v} {FALLBACK_MARK}" for v in fallback}, notes


def eval_table(title: str, results: Mapping[str, Mapping[str, Mapping[str, float]]], metrics: Sequence[str],
               reference: str, draws: int, labels: Mapping[str, str] | None = None,
               notes: Sequence[str] = ()) -> list[str]:
    """Markdown lines of one split: a heading, a table of value [interval] per variant and metric, a table of
    the paired comparison of every other variant to `reference` (column "Δ METRIC vs REF [interval], p":
    variant − reference, its interval over the same draws, the two-sided p), then the notes as footnotes.
    `results` is `learning.evaluation.compare`'s; `labels` renames a variant's row (e.g. a footnote mark)."""
    labels = labels or {}
    sep = "|---" * (len(metrics) + 1) + "|"
    rows = [f"### {title}", "", "| variant | " + " | ".join(metrics) + " |", sep]
    for v, m in results.items():
        cells = [fmt_interval(m[k]["value"], m[k]["lo"], m[k]["hi"]) for k in metrics]
        rows.append(f"| {labels.get(v, v)} | " + " | ".join(cells) + " |")
    others = [v for v in results if v != reference]
    if reference in results and others:
        rows += ["", f"Paired against `{reference}` (the same bootstrap draws): Δ = variant − {reference} [interval],"
                     " two-sided p.", "",
                 "| variant | " + " | ".join(f"Δ {k} vs {reference} [interval], p" for k in metrics) + " |", sep]
        for v in others:
            m = results[v]
            cells = [NA if not _finite(m[k]["diff"]) else
                     f"{fmt_interval(m[k]['diff'], m[k]['diff_lo'], m[k]['diff_hi'], sign=True)} ({fmt_p(m[k]['p'], draws)})"
                     for k in metrics]
            rows.append(f"| {labels.get(v, v)} | " + " | ".join(cells) + " |")
    for note in notes:
        rows += ["", note]
    return rows + [""]


# ---------------------------------------------------------------------------------------------
# HTML
# ---------------------------------------------------------------------------------------------

_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 0 auto; max-width: 1280px;
       padding: 1em 2em; color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #ddd; padding-bottom: .3em; }
h2 { border-bottom: 1px solid #eee; padding-bottom: .2em; margin-top: 1.6em; }
section { margin-bottom: 2em; }
table { border-collapse: collapse; margin: .8em 0 1.2em; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .3em .7em; }
th { background: #f4f5f7; }
tbody tr:nth-child(even) { background: #fafafa; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
code { background: #f4f5f7; padding: 0 .25em; border-radius: 3px; }
.plotly-figure { margin: .5em 0 1.5em; }
"""


def _div_id(fig: go.Figure) -> str:
    return "fig-" + hashlib.sha1(fig.to_json().encode()).hexdigest()[:12]


def figure_div(fig: go.Figure, div_id: str | None = None) -> str:
    """An HTML fragment of the figure without plotly.js (the page embeds it once). The div id derives
    from the figure's content unless given (deterministic bytes; pass one for duplicate figures)."""
    height = fig.layout.height
    body = fig.to_html(
        full_html=False,
        include_plotlyjs=False,
        include_mathjax=False,
        config=PLOTLY_CONFIG,
        div_id=div_id or _div_id(fig),
        default_height=f"{int(height)}px" if height else "500px",
    )
    return f'<div class="plotly-figure">{body}</div>'


def plotly_js() -> str:
    """The plotly.js bundle shipped with the installed plotly package (no network)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def _page(title: str, body: str) -> str:
    t = html.escape(title)
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{t}</title>\n"
        f"<style>{_CSS}</style>\n"
        f"<script type=\"text/javascript\">{plotly_js()}</script>\n"
        f"</head>\n<body>\n<h1>{t}</h1>\n{body}\n</body>\n</html>\n"
    )


def standalone_html(fig: go.Figure, title: str) -> str:
    """A full page of one figure with plotly.js embedded inline: opens offline, no CDN."""
    return _page(title, figure_div(fig))


def render_report(
    title: str, sections: Iterable[tuple[str, str]], tables_markdown: str | None = None
) -> str:
    """One self-contained page: plotly.js inline once in <head>, the markdown tables (GitHub pipe tables,
    with headings and paragraphs around them) as a first "Tables" section of real <table>s, then each
    (heading, html_fragment) as a <section> with an <h2>. Fragments are inserted as they are (HTML)."""
    parts = []
    if tables_markdown:
        parts.append(_section("Tables", markdown_to_html(tables_markdown), "tables"))
    for k, (heading, fragment) in enumerate(sections):
        parts.append(_section(heading, fragment, f"section-{k}"))
    return _page(title, "\n".join(parts))


def _section(heading: str, fragment: str, sid: str) -> str:
    return f'<section id="{sid}">\n<h2>{html.escape(heading)}</h2>\n{fragment}\n</section>'


# ---------------------------------------------------------------------------------------------
# A tiny markdown converter: GitHub pipe tables, ATX headings, paragraphs, `code`, **bold**
# ---------------------------------------------------------------------------------------------

_SEP_CELL = re.compile(r"^\s*:?-{1,}:?\s*$")
#: a number (or n/a) with optional suffixes: %, [interval], (note), ±error — right-aligned cells
_NUMBER = re.compile(r"^([+\-−]?(\d+(\.\d*)?|\.\d+)([eE][+\-]?\d+)?|n/a)(\s*(%|\[[^\]]*\]|\([^)]*\)|±.*))*$")


def split_row(line: str) -> list[str]:
    """Cells of one pipe-table row: optional outer pipes, `\\|` is a literal pipe, cells stripped."""
    s = line.strip()
    if s.startswith("|"):
        s = s[1:]
    if s.endswith("|") and not s.endswith("\\|"):
        s = s[:-1]
    cells, cur, i = [], [], 0
    while i < len(s):
        ch = s[i]
        if ch == "\\" and i + 1 < len(s) and s[i + 1] == "|":
            cur.append("|")
            i += 2
            continue
        if ch == "|":
            cells.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
        i += 1
    cells.append("".join(cur).strip())
    return cells


def _is_separator(line: str) -> bool:
    if "-" not in line:
        return False
    cells = split_row(line)
    return bool(cells) and all(_SEP_CELL.match(c) for c in cells)


def _align(cell: str) -> str | None:
    c = cell.strip()
    if c.startswith(":") and c.endswith(":"):
        return "center"
    if c.endswith(":"):
        return "right"
    if c.startswith(":"):
        return "left"
    return None


def parse_pipe_table(lines: Sequence[str]) -> tuple[list[str], list[str | None], list[list[str]]]:
    """(header, alignments, rows) of a pipe table given as its lines (header, separator, body).
    Body rows are padded with empty cells or cut to the header's width, as GitHub renders them."""
    if len(lines) < 2 or not _is_separator(lines[1]):
        raise ValueError("a pipe table needs a header row and a separator row")
    header = split_row(lines[0])
    aligns = [_align(c) for c in split_row(lines[1])]
    n = len(header)
    aligns = (aligns + [None] * n)[:n]
    rows = [(split_row(ln) + [""] * n)[:n] for ln in lines[2:]]
    return header, aligns, rows


def _inline(text: str) -> str:
    out = html.escape(text, quote=False)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    out = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)
    return out


def table_html(header: Sequence[str], aligns: Sequence[str | None], rows: Sequence[Sequence[str]]) -> str:
    def cell(tag: str, text: str, align: str | None) -> str:
        attrs = f' style="text-align:{align}"' if align else ""
        if tag == "td" and align is None and _NUMBER.match(text.strip()):
            attrs = ' class="num"'
        return f"<{tag}{attrs}>{_inline(text)}</{tag}>"

    head = "".join(cell("th", h, a) for h, a in zip(header, aligns))
    body = "\n".join("<tr>" + "".join(cell("td", c, a) for c, a in zip(r, aligns)) + "</tr>" for r in rows)
    return f"<table>\n<thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody>\n</table>"


def markdown_to_html(md: str) -> str:
    """GitHub pipe tables → <table>; `#`..`######` headings → <h3>..<h6> (the page owns h1/h2);
    other non-blank runs → <p>; everything escaped. Enough for the evaluate stage's tables.md."""
    lines = md.splitlines()
    out: list[str] = []
    para: list[str] = []

    def flush() -> None:
        if para:
            out.append("<p>" + _inline(" ".join(s.strip() for s in para)) + "</p>")
            para.clear()

    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        if not stripped:
            flush()
            i += 1
            continue
        m = re.match(r"^(#{1,6})\s+(.*?)\s*#*\s*$", stripped)
        if m:
            flush()
            level = min(6, len(m.group(1)) + 2)
            out.append(f"<h{level}>{_inline(m.group(2))}</h{level}>")
            i += 1
            continue
        if "|" in stripped and i + 1 < len(lines) and _is_separator(lines[i + 1]):
            flush()
            j = i + 2
            while j < len(lines) and lines[j].strip() and "|" in lines[j]:
                j += 1
            out.append(table_html(*parse_pipe_table(lines[i:j])))
            i = j
            continue
        para.append(line)
        i += 1
    flush()
    return "\n".join(out)
