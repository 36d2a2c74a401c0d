"""A contact frame as a static inline SVG: a side view of the tool's points coloured by the contact probability c,
the forces as arrows, the table as a dashed line, one panel per model (or the truth) side by side.

No script and no WebGL: it shows the moment the page is parsed and in every browser (the report's first screen),
and weighs a few tens of kB. The view looks along the horizontal axis across which the tool is thinnest, so a
scraper's blade is seen flat and its edge on the table; z is up, one scale for every panel (equal aspect).
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from plotly.colors import sequential

from report.figures import FORCE_COLOR, FORCE_THRESHOLD

#: viridis, the colour scale of c in the 3-D views (figures.PROB_COLORSCALE)
_VIRIDIS = np.array([[int(h[k : k + 2], 16) for k in (1, 3, 5)] for h in sequential.Viridis], dtype=np.float64)


@dataclass(frozen=True)
class Panel:
    """One side of the frame: a title, c of every point (P,), force arrows (A, 2, 3) as world segments point → tip,
    and a caption under it."""

    title: str
    prob: np.ndarray
    arrows: np.ndarray
    caption: str = ""


def viridis(c: np.ndarray) -> list[str]:
    """Hex colours of c in [0, 1] (clipped; NaN reads as 0) on viridis, linearly between its ten stops."""
    x = np.clip(np.nan_to_num(np.asarray(c, dtype=np.float64)), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    lo = np.minimum(np.floor(x).astype(int), len(_VIRIDIS) - 2)
    rgb = _VIRIDIS[lo] + (x - lo)[:, None] * (_VIRIDIS[lo + 1] - _VIRIDIS[lo])
    return ["#{:02x}{:02x}{:02x}".format(*v) for v in np.round(rgb).astype(int)]


def force_arrows(
    points: np.ndarray, forces: Sequence[np.ndarray], threshold: float = FORCE_THRESHOLD, fraction: float = 0.2
) -> list[np.ndarray]:
    """Arrows (A, 2, 3) of each side's forces (P, 3) N above threshold, with one metres-per-newton for every side:
    the largest force of any side spans `fraction` of the cloud's extent (as figures.contact_view draws them)."""
    pts = np.asarray(points, dtype=np.float64)
    mags = [np.linalg.norm(np.nan_to_num(np.asarray(f, dtype=np.float64)), axis=1) for f in forces]
    fmax = max((float(m.max()) for m in mags if m.size), default=0.0)
    extent = float(np.ptp(pts, axis=0).max()) if len(pts) else 0.0
    scale = fraction * (extent or 1.0) / fmax if fmax > 0 else 0.0
    out = []
    for f, m in zip(forces, mags, strict=True):
        keep = m > threshold
        p = pts[keep]
        out.append(
            np.stack([p, p + np.nan_to_num(np.asarray(f, dtype=np.float64))[keep] * scale], axis=1)
            if keep.any() and scale > 0
            else np.zeros((0, 2, 3))
        )
    return out


def side_axis(points: np.ndarray) -> np.ndarray:
    """The horizontal unit vector the view draws left to right: the cloud's widest horizontal direction (the
    principal axis of its x, y), so the eye looks along the thinnest one."""
    xy = np.asarray(points, dtype=np.float64)[:, :2]
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if len(xy) < 2:
        return np.array([1.0, 0.0, 0.0])
    _, _, vt = np.linalg.svd(xy - xy.mean(axis=0), full_matrices=False)
    u = vt[0] if vt[0][np.argmax(np.abs(vt[0]))] > 0 else -vt[0]  # a fixed sign: the same view for the same cloud
    return np.array([u[0], u[1], 0.0])


def _fmt(x: float) -> str:
    return f"{x:.1f}"


def frame_svg(
    points: np.ndarray,
    panels: Sequence[Panel],
    *,
    table_z: float | None = None,
    panel_width: int = 380,
    panel_height: int = 250,
    svg_id: str | None = None,
    label: str = "",
) -> str:
    """One <svg> of the panels side by side and a colour bar of c; every panel draws the same points (P, 3) in
    the same side view and scale, coloured by its own c (high c drawn last, on top), its arrows in FORCE_COLOR."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    u = side_axis(pts)
    everything = np.concatenate([pts, *(p.arrows.reshape(-1, 3) for p in panels)])
    everything = everything[np.all(np.isfinite(everything), axis=1)]
    h, v = everything @ u, everything[:, 2]
    if table_z is not None:
        v = np.append(v, table_z)
    pad_top, pad_bottom, margin = 22, 30, 10
    lo_h, hi_h, lo_v, hi_v = float(h.min()), float(h.max()), float(v.min()), float(v.max())
    span = max(hi_h - lo_h, hi_v - lo_v, 1e-6)
    scale = min(
        (panel_width - 2 * margin) / max(hi_h - lo_h, span * 0.05),
        (panel_height - pad_top - pad_bottom - 2 * margin) / max(hi_v - lo_v, span * 0.05),
    )
    cx, cy = (lo_h + hi_h) / 2, (lo_v + hi_v) / 2
    mid_y = pad_top + (panel_height - pad_top - pad_bottom) / 2

    def to_px(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return panel_width / 2 + (w @ u - cx) * scale, mid_y - (w[..., 2] - cy) * scale

    bar = 60
    width = panel_width * len(panels) + bar
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {panel_height}" width="{width}" '
        f'height="{panel_height}"'
        + (f' id="{html.escape(svg_id)}"' if svg_id else "")
        + f' role="img" aria-label="{html.escape(label)}" font-family="sans-serif" font-size="13">',
        '<defs><marker id="arrowhead" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="5" markerHeight="5" '
        f'orient="auto-start-reverse"><path d="M0,0L10,5L0,10z" fill="{FORCE_COLOR}"/></marker>'
        '<linearGradient id="cbar" x1="0" y1="1" x2="0" y2="0">'
        + "".join(
            f'<stop offset="{k / 10:.1f}" stop-color="{c}"/>' for k, c in enumerate(viridis(np.linspace(0, 1, 11)))
        )
        + "</linearGradient></defs>",
    ]
    px, py = to_px(pts)
    for k, panel in enumerate(panels):
        c = np.asarray(panel.prob, dtype=np.float64).reshape(-1)
        if len(c) != len(pts):
            raise ValueError(f"{panel.title}: c {c.shape} must have one value per point ({len(pts)})")
        parts.append(
            f'<g transform="translate({k * panel_width},0)"><rect x="0.5" y="0.5" width="{panel_width - 1}" '
            f'height="{panel_height - 1}" fill="white" stroke="#ddd"/>'
            f'<text x="{panel_width / 2}" y="16" text-anchor="middle" font-weight="bold">'
            f"{html.escape(panel.title)}</text>"
        )
        if table_z is not None:
            ty = _fmt(mid_y - (table_z - cy) * scale)
            parts.append(
                f'<line x1="{margin}" x2="{panel_width - margin}" y1="{ty}" y2="{ty}" stroke="#888" '
                'stroke-dasharray="4 3"/>'
            )
        order = np.argsort(np.nan_to_num(c), kind="stable")
        colors = viridis(c)
        parts.append(
            "".join(f'<circle cx="{_fmt(px[i])}" cy="{_fmt(py[i])}" r="2.4" fill="{colors[i]}"/>' for i in order)
        )
        if len(panel.arrows):
            (x0, y0), (x1, y1) = to_px(panel.arrows[:, 0]), to_px(panel.arrows[:, 1])
            parts.append(
                f'<g stroke="{FORCE_COLOR}" stroke-width="1.6" stroke-opacity="0.8" marker-end="url(#arrowhead)">'
                + "".join(
                    f'<line x1="{_fmt(a)}" y1="{_fmt(b)}" x2="{_fmt(c_)}" y2="{_fmt(d)}"/>'
                    for a, b, c_, d in zip(x0, y0, x1, y1, strict=True)
                )
                + "</g>"
            )
        parts.append(
            f'<text x="{panel_width / 2}" y="{panel_height - 10}" text-anchor="middle" fill="#444">'
            f"{html.escape(panel.caption)}</text></g>"
        )
    x = panel_width * len(panels) + 14
    parts.append(
        f'<rect x="{x}" y="{pad_top + 8}" width="12" height="{panel_height - pad_top - pad_bottom - 16}" '
        'fill="url(#cbar)"/>'
        f'<text x="{x + 16}" y="{pad_top + 16}">1</text>'
        f'<text x="{x + 16}" y="{panel_height - pad_bottom - 8}">0</text>'
        f'<text x="{x - 2}" y="{pad_top + 2}">c</text></svg>'
    )
    return "".join(parts)


def _values(v: object) -> np.ndarray:
    """A trace's array as read back from plotly JSON: a list (None: NaN) or a typed array {dtype, bdata[, shape]}."""
    if isinstance(v, dict) and "bdata" in v:
        a = np.frombuffer(base64.b64decode(v["bdata"]), dtype=np.dtype(v["dtype"])).astype(np.float64)
        return a.reshape([int(n) for n in str(v["shape"]).split(",")]) if v.get("shape") else a
    return np.array([np.nan if x is None else x for x in (v or ())], dtype=np.float64)


def panels_of_contact_view(fig: object) -> tuple[np.ndarray, list[Panel]]:
    """(points, [prediction, ground truth]) of a figures.contact_view figure (a go.Figure, e.g. the evaluate
    stage's view read back from JSON): each scene's marker trace gives c, its line trace the arrows."""
    import plotly.graph_objects as go

    assert isinstance(fig, go.Figure)
    points = None
    panels = []
    titles = [a.text for a in fig.layout.annotations] or ["prediction", "ground truth"]
    for k, scene in enumerate(("scene", "scene2")):
        traces = [t for t in fig.data if isinstance(t, go.Scatter3d) and (t.scene or "scene") == scene]
        markers = next(t for t in traces if t.mode == "markers")
        xyz = np.c_[_values(markers.x), _values(markers.y), _values(markers.z)]
        points = xyz if points is None else points
        arrows = np.zeros((0, 2, 3))
        for t in traces:
            if t.mode == "lines":
                seg = np.c_[_values(t.x), _values(t.y), _values(t.z)]
                arrows = seg.reshape(-1, 3, 3)[:, :2]  # point, tip, the None break
        panels.append(Panel(titles[k] if k < len(titles) else scene, _values(markers.customdata).reshape(-1), arrows))
    if points is None:
        raise ValueError("not a contact view: no 3-D marker trace")
    return points, panels
