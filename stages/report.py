"""Stage `report`: one static, offline HTML page of the evaluation, the training curves, the views and the diagnosis."""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np
import plotly.io as pio

from pipeline.context import StageContext
from pipeline.registry import VARIANTS
from pipeline.store import Artifact
from report.fields_view import episode_view
from report.figures import curves_figure
from report.html import figure_div, markdown_to_html, render_report
from report.tables import crayon_side_table, semantic_table

VIEWS = (("torque", "Torque implied by the predicted forces vs the tactile wrench"),
         ("scraper-contact", "A real scraper frame"), ("crayon-contact", "A real crayon frame (class unseen in real training)"),
         ("peeler-contact", "A real peeler frame (qualitative)"))


def _um(x: float) -> str:
    return f"{x * 1e6:.1f} µm"


def diagnose_sections(d: dict, plots: Path) -> list[tuple[str, str]]:
    """The diagnosis: verdict table, candidates, held-out RMSE by step, where the residual lives, a quiver."""
    h = d["heldout_rmse"]
    u = d["unexplained"]
    summary = (f"<p>held-out RMSE of the model {_um(h['model'])} against a noise floor of {_um(h['noise_floor'])} "
               f"({h['model'] / h['noise_floor']:.2f}×); after the accepted effects {_um(h['final'])}. "
               f"Accepted: {', '.join(d['accepted']) or 'none'}. "
               f"Ambiguous: {'; '.join(' / '.join(p) for p in d['ambiguous']) or 'none'}. "
               f"Unexplained structure: {'yes, carried by ' + (', '.join(u['covariates']) or 'no single covariate') if u['flag'] else 'no'}."
               "</p><p>Switch an accepted effect on with <code>scf effects add NAME</code>, then <code>dvc repro</code>.</p>")
    rows = "".join(
        f"<tr><td>{c['name']}</td><td>{c['verdict']}</td><td>{c['heldout_gain']:.3f}</td>"
        f"<td>[{c['gain_ci'][0]:.3f}, {c['gain_ci'][1]:.3f}]</td><td>{c['p_value']:.2g}</td>"
        f"<td>{html.escape(', '.join(f'{k}={v:.4g}' for k, v in c['params'].items()))}</td></tr>"
        for c in d["candidates"])
    table = ("<table><tr><th>effect</th><th>verdict</th><th>held-out gain</th><th>95 % interval</th><th>p</th>"
             f"<th>fitted params</th></tr>{rows}</table>")
    out = [("Diagnose: model vs measurements", summary + table)]
    for name, heading in (("steps", "Held-out RMSE by step"), ("where", "Where the residual lives"),
                          ("grid", "Residual on the marker grid")):
        path = plots / f"{name}.json"
        if path.is_file():
            out.append((heading, figure_div(pio.from_json(path.read_text()), div_id=f"diagnose-{name}")))
    worst = plots / f"quiver-{d['worst_episodes'][0]}.json" if d["worst_episodes"] else None
    if worst is not None and worst.is_file():
        out.append(("Worst episode: measured, replayed and residual shear",
                    figure_div(pio.from_json(worst.read_text()), div_id="diagnose-quiver")))
    return out


CRAYON_NOTE = ("Directional accuracy (the share of trials whose chosen end is the handle's) with 95 % Wilson "
               "intervals; Fisher's exact test, two-sided, with against without the semantic field. The seed's "
               "real-robot figures: baseline 63.3 % seen, 40.0 % unseen; with the semantic field 93.3 %, 93.3 %.")


#: frames of the SCField view at most (evenly spread over the episode): the page stays small
FIELD_VIEW_FRAMES = 24


def fields_section(fields: Artifact) -> tuple[str, str] | None:
    """The SCField export's measured episode with the most contact points, in 3-D with a slider; None if empty."""
    start, stop, contact = fields.numpy("episode_start"), fields.numpy("episode_stop"), fields.numpy("contact")
    if not len(start):
        return None
    e = int(np.argmax([contact[lo:hi].sum() for lo, hi in zip(start, stop, strict=True)]))
    rows = np.unique(np.linspace(start[e], stop[e] - 1, FIELD_VIEW_FRAMES).round().astype(np.int64))
    fig = episode_view(fields.numpy("xyz_world")[rows], fields.numpy("part_prob")[rows].argmax(-1),
                       fields.attrs["part_names"], fields.numpy("contact_prob")[rows], fields.numpy("force")[rows],
                       fields.numpy("time")[rows], title=f"measured episode {int(fields.numpy('episode_id')[e])}: "
                       f"{fields.attrs['variant']} contact field (docs/fields-format.md)")
    return "The SCField export: a measured episode", figure_div(fig, div_id="fields-episode")


def run(ctx: StageContext) -> None:
    tables = ctx.read_text("eval_tables")
    views = ctx.read_dir("eval_views")
    curves = {v: ctx.read_variant_json("curves", v)["curves"] for v in VARIANTS}
    cal = ctx.read_json("calibration")
    sections = [("Training curves", figure_div(curves_figure(curves, title="training loss per epoch")))]
    correlation_file = views / "torque_correlation.json"
    for name, heading in VIEWS:
        path = views / f"{name}.json"
        if path.is_file():
            sections.append((heading, figure_div(pio.from_json(path.read_text()), div_id=name)))
    if correlation_file.is_file():
        corr = json.loads(correlation_file.read_text())
        rows = "".join(f"<tr><td>{v}</td><td>{'—' if r is None else f'{r:.3f}'}</td></tr>" for v, r in corr.items())
        sections.append(("Torque correlation", f"<table><tr><th>variant</th><th>Pearson r</th></tr>{rows}</table>"))
    if (field := fields_section(ctx.read("fields_measured"))) is not None:
        sections.append(field)
    sections.append(("The semantic field: part IoU and mIoU (stage semantic, docs/semantic.md)",
                     markdown_to_html("\n".join(semantic_table(ctx.read_json("semantic_metrics"))))))
    sections.append(("Crayon side: which end to approach (stage crayon-side, docs/crayon-side.md)",
                     markdown_to_html("\n".join([*crayon_side_table(ctx.read_json("crayon_side_metrics")), CRAYON_NOTE]))))
    sections += diagnose_sections(ctx.read_json("diagnose"), ctx.read_dir("diagnose_plots"))
    sections.append(("Calibration", f"<p>gain {cal['gain']:.4f} (scale {cal['scale']:.4f}), R² {cal['fit']['r2']:.4f}; "
                                    f"loading/unloading gap {cal['loading_unloading_gap']['mean_abs_relative']:.1%}</p>"))
    ctx.output_file("report").write_text(render_report("SCF contact-field report", sections, tables))
