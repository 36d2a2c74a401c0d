"""Stage `report`: one static, offline HTML page of the evaluation, the training curves, the views and the diagnosis."""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np
import plotly.io as pio

from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.registry import VARIANTS
from pipeline.store import Artifact
from report.fields_view import episode_view
from report.figures import curves_figure, loop_figure
from report.html import figure_div, markdown_to_html, render_report
from report.loop import LOOP, load_loop, markdown, step_table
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
    out = [("Diagnose: model vs measurements", summary + findings_html(d) + table)]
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


def findings_html(d: dict) -> str:
    """What no sensor effect models (the rest field, the recorded pose's drift, the recorded geometry) and
    the training params that make the model robust to it."""
    items = []
    rest = d.get("rest")
    if rest:
        w = rest["statistics"][rest["worst"]]
        items.append(f"rest field ({rest['worst']}): {w['outside']:.0%} of the measured episodes outside the simulator's "
                     f"central {rest['coverage']:.0%}" + (" (remedy applied)" if rest.get("applied") else ""))
    drift = d.get("in_hand_drift", {})
    if drift.get("fitted"):
        e = drift["pose_error_rms"]
        items.append(f"in-hand drift of the recorded pose: {e['rotation_deg']:.2f}° and {e['translation_mm']:.2f} mm RMS "
                     "per axis over an episode (fitted and taken out of the replay)")
    geo = d.get("geometry")
    if geo:
        g = geo["contact_gap"]
        items.append(f"contact gap above the table: spread {g['measured_spread'] * 1e3:.2f} mm against the simulator's "
                     f"{g['sim_spread'] * 1e3:.2f} mm; one-sided scans: {geo['scan']['one_sided_share']:.0%}")
    remedies = {k: v for key in ("rest", "in_hand_drift", "geometry") for k, v in d.get(key, {}).get("remedy", {}).items()}
    shown = ", ".join(f"<code>{html.escape(k)}: {html.escape(str(v))}</code>" for k, v in remedies.items())
    return ("<p>What no sensor effect models:</p><ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in items) + "</ul>"
            + (f"<p>Remedies ({shown}): <code>scf effects remedies --apply</code>, then <code>dvc repro</code>.</p>"
               if remedies else "")) if items else ""


def loop_section(path: Path) -> tuple[str, str] | None:
    """The before/after panel of the diagnose loop (loop.json, `scf loop record`), when it has steps."""
    try:
        steps = load_loop(path)["steps"]
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if not steps:
        return None
    rows = step_table(steps)
    note = ("F1 against the truth the tables use (the oracle on real splits), 95 % episode-bootstrap intervals; "
            "recovery: (sim-only F1 − sim-only at the first step) / (aligned − sim-only at the first step), the "
            "same draws for every step (the steps score the same frames); aligned change: aligned F1 − aligned at the "
            "first step. A step recorded at several training seeds (train.seed) shows the mean of its runs, and its "
            "intervals resample the runs as well as the episodes.")
    return ("The diagnose loop, step by step (loop.json; docs/closing-the-gap.md)",
            markdown_to_html("\n".join([*markdown(rows), "", note])) + figure_div(loop_figure(rows), div_id="loop"))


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
    if (loop := loop_section(ctx.root / LOOP)) is not None:
        sections.append(loop)
    sections.append(("Calibration", f"<p>gain {cal['gain']:.4f} (scale {cal['scale']:.4f}), R² {cal['fit']['r2']:.4f}; "
                                    f"loading/unloading gap {cal['loading_unloading_gap']['mean_abs_relative']:.1%}</p>"))
    ctx.output_file("report").write_text(render_report("SCF contact-field report", sections, tables))
