"""Stage `report`: one static, offline HTML page of the evaluation, the training curves and the views."""

from __future__ import annotations

import json

import plotly.io as pio

from learning.report import curves_figure, figure_div, render_report
from pipeline.context import StageContext
from pipeline.registry import VARIANTS

VIEWS = (("torque", "Torque implied by the predicted forces vs the tactile wrench"),
         ("scraper-contact", "A real scraper frame"), ("crayon-contact", "A real crayon frame (class unseen in real training)"),
         ("peeler-contact", "A real peeler frame (qualitative)"))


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
    sections.append(("Calibration", f"<p>gain {cal['gain']:.4f} (scale {cal['scale']:.4f}), R² {cal['fit']['r2']:.4f}; "
                                    f"loading/unloading gap {cal['loading_unloading_gap']['mean_abs_relative']:.1%}</p>"))
    ctx.output_file("report").write_text(render_report("SCF contact-field report", sections, tables))
