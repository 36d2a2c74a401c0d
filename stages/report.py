"""Stage `report`: one static, offline HTML page that opens with the answer (the headline against the paper's
Tables I–II, a real scraper frame by aligned and sim-only, the diagnosis, the next command) and then goes question
by question: results, where it fails, the diagnosis and the loop, the SCField and the semantic field, the policy
half (the paper's Tables III–V and a rollout per task, report/policy.py), calibration and data quality, the full
tables (folded)."""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np
import plotly.io as pio

from learning.metrics import f1_pooled
from learning.orderings import ORDERINGS
from learning.predict import MEASURED_KEYS, PredictError, load_model, predict, recording_inputs
from learning.train import torch_threads
from physics.calibration import MarkerCalibration
from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.registry import VARIANTS
from pipeline.store import Artifact
from report.fields_view import episode_view
from report.figures import curves_figure, loop_figure
from report.frame_svg import Panel, force_arrows, frame_svg, panels_of_contact_view
from report.headline import first_screen
from report.html import Chapter, folded_markdown, markdown_to_html, render_report, report_figure
from report.loop import LOOP, load_loop, markdown, step_table
from report.policy import policy_sections
from report.tables import NEAR_SURFACE_HEADING, crayon_side_table, semantic_table
from schemas.params import TrainParams
from stages.datasets import check_model_calibration, marker_calibration


def _um(x: float) -> str:
    return f"{x * 1e6:.1f} µm"


def diagnose_sections(d: dict, plots: Path) -> list[tuple[str, str]]:
    """The diagnosis: verdict table, candidates, held-out RMSE by step, where the residual lives, a quiver."""
    h = d["heldout_rmse"]
    u = d["unexplained"]
    summary = (
        f"<p>held-out RMSE of the model {_um(h['model'])} against a noise floor of {_um(h['noise_floor'])} "
        f"({h['model'] / h['noise_floor']:.2f}×); after the accepted effects {_um(h['final'])}. "
        f"Accepted: {', '.join(d['accepted']) or 'none'}. "
        f"Ambiguous: {'; '.join(' / '.join(p) for p in d['ambiguous']) or 'none'}. "
        "Unexplained structure: "
        f"{'yes, carried by ' + (', '.join(u['covariates']) or 'no single covariate') if u['flag'] else 'no'}."
        "</p><p>Switch an accepted effect on with <code>scf effects add NAME</code>, then <code>dvc repro</code>.</p>"
    )
    rows = "".join(
        f"<tr><td>{c['name']}</td><td>{c['verdict']}</td><td>{c['heldout_gain']:.3f}</td>"
        f"<td>[{c['gain_ci'][0]:.3f}, {c['gain_ci'][1]:.3f}]</td><td>{c['p_value']:.2g}</td>"
        f"<td>{html.escape(', '.join(f'{k}={v:.4g}' for k, v in c['params'].items()))}</td></tr>"
        for c in d["candidates"]
    )
    table = (
        "<table><tr><th>effect</th><th>verdict</th><th>held-out gain</th><th>95 % interval</th><th>p</th>"
        f"<th>fitted params</th></tr>{rows}</table>"
    )
    out = [("Diagnose: model vs measurements", summary + table)]
    for name, heading in (
        ("steps", "Held-out RMSE by step"),
        ("where", "Where the residual lives"),
        ("grid", "Residual on the marker grid"),
    ):
        path = plots / f"{name}.json"
        if path.is_file():
            out.append((heading, report_figure(pio.from_json(path.read_text()), div_id=f"diagnose-{name}")))
    worst = plots / f"quiver-{d['worst_episodes'][0]}.json" if d["worst_episodes"] else None
    if worst is not None and worst.is_file():
        out.append(
            (
                "Worst episode: measured, replayed and residual shear",
                report_figure(pio.from_json(worst.read_text()), div_id="diagnose-quiver"),
            )
        )
    return out


def sim_episodes_html(dyn: Artifact) -> str | None:
    """Which sim episodes simulate flagged implausible (physics/plausibility.py) and why: training and evaluation
    leave them out. None when there are none (the page of a clean run keeps its bytes)."""
    flagged = dyn.numpy("implausible")
    if not flagged.any():
        return None
    bits, reasons = dyn.numpy("implausible_reason"), dyn.attrs["implausible_reasons"]
    util, diff = dyn.numpy("grip_utilization"), dyn.numpy("pad_disagreement")
    items = "".join(
        f"<li>episode {e}: {', '.join(r.replace('_', ' ') for i, r in enumerate(reasons) if bits[e] >> i & 1)} "
        f"(peak grip utilization {util[e]:.2f}, peak disagreement with the pads' load {diff[e]:.2f} N)</li>"
        for e in np.flatnonzero(flagged)
    )
    return (
        f"<p>{int(flagged.sum())} of {len(flagged)} simulated episodes implausible (a grasp wrench no grip holds, or "
        "one the pads' load does not explain; physics/plausibility.py), left out of training and evaluation:</p>"
        f"<ul>{items}</ul>"
    )


def findings_html(d: dict) -> str:
    """What no sensor effect models (the rest field, the recorded pose's drift, the recorded geometry) and
    the training params that make the model robust to it."""
    items = []
    rest = d.get("rest")
    if rest:
        w = rest["statistics"][rest["worst"]]
        items.append(
            f"rest field ({rest['worst']}): {w['outside']:.0%} of the measured episodes outside the simulator's "
            f"central {rest['coverage']:.0%}" + (" (remedy applied)" if rest.get("applied") else "")
        )
    drift = d.get("in_hand_drift", {})
    if drift.get("fitted"):
        e = drift["pose_error_rms"]
        items.append(
            f"in-hand drift of the recorded pose: {e['rotation_deg']:.2f}° and {e['translation_mm']:.2f} mm RMS "
            "per axis over an episode (fitted and taken out of the replay)"
        )
    geo = d.get("geometry")
    if geo:
        g = geo["contact_gap"]
        items.append(
            f"contact gap above the table: spread {g['measured_spread'] * 1e3:.2f} mm against the simulator's "
            f"{g['sim_spread'] * 1e3:.2f} mm; one-sided scans: {geo['scan']['one_sided_share']:.0%}"
        )
    remedies = {
        k: v for key in ("rest", "in_hand_drift", "geometry") for k, v in d.get(key, {}).get("remedy", {}).items()
    }
    shown = ", ".join(f"<code>{html.escape(k)}: {html.escape(str(v))}</code>" for k, v in remedies.items())
    return (
        (
            "<p>What no sensor effect models:</p><ul>"
            + "".join(f"<li>{html.escape(i)}</li>" for i in items)
            + "</ul>"
            + (
                f"<p>Remedies ({shown}): <code>scf effects remedies --apply</code>, then <code>dvc repro</code>.</p>"
                if remedies
                else ""
            )
        )
        if items
        else ""
    )


def loop_section(rows: list[dict]) -> tuple[str, str] | None:
    """The before/after panel of the diagnose loop (loop.json's steps as report.loop.step_table rows), if any."""
    if not rows:
        return None
    note = (
        "F1 against the truth the tables use (the oracle on real splits), 95 % episode-bootstrap intervals; "
        "recovery: (sim-only F1 − sim-only at the first step) / (aligned − sim-only at the first step), the "
        "same draws for every step (the steps score the same frames); aligned change: aligned F1 − aligned at the "
        "first step. A step recorded at several training seeds (train.seed) shows the mean of its runs, and its "
        "intervals resample the runs as well as the episodes."
    )
    return (
        "The diagnose loop, step by step (loop.json; docs/closing-the-gap.md)",
        markdown_to_html("\n".join([*markdown(rows), "", note])) + report_figure(loop_figure(rows), div_id="loop"),
    )


CRAYON_NOTE = (
    "Directional accuracy (the share of trials whose chosen end is the handle's) with 95 % Wilson "
    "intervals; Fisher's exact test, two-sided, with against without the semantic field. The paper's "
    "real-robot figures: baseline 63.3 % seen, 40.0 % unseen; with the semantic field 93.3 %, 93.3 %."
)


#: frames of the SCField view at most (evenly spread over the episode): the page stays small
FIELD_VIEW_FRAMES = 8


def fields_section(fields: Artifact) -> tuple[str, str] | None:
    """The SCField export's measured episode with the most contact points, in 3-D with a slider; None if empty."""
    start, stop, contact = fields.numpy("episode_start"), fields.numpy("episode_stop"), fields.numpy("contact")
    if not len(start):
        return None
    e = int(np.argmax([contact[lo:hi].sum() for lo, hi in zip(start, stop, strict=True)]))
    rows = np.unique(np.linspace(start[e], stop[e] - 1, FIELD_VIEW_FRAMES).round().astype(np.int64))
    fig = episode_view(
        fields.numpy("xyz_world")[rows],
        fields.numpy("part_prob")[rows].argmax(-1),
        fields.attrs["part_names"],
        fields.numpy("contact_prob")[rows],
        fields.numpy("force")[rows],
        fields.numpy("time")[rows],
        title=f"measured episode {int(fields.numpy('episode_id')[e])}: "
        f"{fields.attrs['variant']} contact field (docs/fields-format.md)",
    )
    k = int(rows[np.argmax(contact[rows].sum(1))])  # its frame with the most contact, drawn statically
    xyz, prob = fields.numpy("xyz_world")[k].astype(np.float64), fields.numpy("contact_prob")[k].astype(np.float64)
    (arrows,) = force_arrows(xyz, [fields.numpy("force")[k]])
    t = float(fields.numpy("time")[k])
    svg = frame_svg(
        xyz,
        [
            Panel(
                f"{fields.attrs['variant']} at t = {t:.2f} s",
                prob,
                arrows,
                f"{int(contact[k].sum())} points in contact (the model's threshold)",
            )
        ],
        svg_id="fields-episode-svg",
        label="the SCField export, one measured frame",
    )
    return "The SCField export: a measured episode", (
        f"{svg}<details><summary>interactive 3-D view of the episode ({len(rows)} frames; slider, colour by part or "
        f"contact; WebGL)</summary>{report_figure(fig, div_id='fields-episode')}</details>"
    )


#: the stage's random streams (ctx.rng(name)): the environment points of the first screen's scraper frame
RNG_STREAMS = {"frame": 0}
#: the two models the first screen sets side by side on a real frame (the paper's central claim: aligned ≫ sim-only)
FRAME_VARIANTS = ("aligned", "sim-only")


def _caption(prob: np.ndarray, force: np.ndarray, truth: np.ndarray | None) -> str:
    f1 = "" if truth is None else f"F1 {f1_pooled(prob, truth):.2f} · "
    return f"{f1}{int(np.sum(prob >= 0.5))} points at c ≥ 0.5 · |Σf| {np.linalg.norm(force.sum(0)):.2f} N"


def scraper_rows(ev: Artifact) -> np.ndarray:
    """The measured frames the evaluate stage scored on its real scraper split (eval_frames.zarr `ev`)."""
    split, variant, frames = ev.numpy("split"), ev.numpy("variant"), ev.numpy("frame")
    return frames[
        (split == list(ev.attrs["split_names"]).index("real_scraper"))
        & (variant == list(ev.attrs["variant_names"]).index("aligned"))
    ]


def scraper_frame(
    rows: np.ndarray,
    truth: Artifact,
    truth_name: str,
    m: Artifact,
    markers: MarkerCalibration,
    models: dict[str, Path],
    t: TrainParams,
    rngs: dict[str, np.random.Generator],
) -> tuple[str, int, int]:
    """(SVG, episode, frame) of the evaluate stage's real scraper view frame (of its scored `rows`, the one with the
    most true contact) predicted by FRAME_VARIANTS (`models`, each drawing its environment points from its
    `rngs` entry) beside the `truth` (labels of the measured frames, `truth_name` on its panel)."""
    t_prob = truth.array("prob").get_orthogonal_selection((rows,))
    k = int(np.argmax(t_prob.sum(1)))  # evaluate's choice for its view (report/figures.contact_view)
    frame, t_prob = int(rows[k]), np.asarray(t_prob[k], dtype=np.float64)
    t_force = np.asarray(truth.array("force").get_orthogonal_selection(([frame],))[0], dtype=np.float64)
    measured = {key: m.numpy(key) for key in MEASURED_KEYS}
    inputs = list(recording_inputs(measured, markers, [frame]))
    preds = {}
    with torch_threads(1):
        for v in FRAME_VARIANTS:
            try:
                model = load_model(models[v])
            except PredictError as exc:
                raise UserError(f"report: models/{v}: {exc}") from None
            check_model_calibration(model.config, markers, f"report: models/{v}")
            got = predict(model, inputs, rngs[v], env_points=t.env_points, env_radius=t.env_radius, batch=1)
            preds[v] = (got.prob[0].astype(np.float64), got.force[0].astype(np.float64))
    points = inputs[0].tool_points
    sides = [*((v, *preds[v]) for v in FRAME_VARIANTS), (truth_name, t_prob, t_force)]
    arrows = force_arrows(points, [f for _, _, f in sides])
    panels = [
        Panel(name, c, a, _caption(c, f, None if name == sides[-1][0] else t_prob))
        for (name, c, f), a in zip(sides, arrows, strict=True)
    ]
    episode = int(measured["episode"][frame])
    lo = int(measured["frame_offsets"][episode])
    svg = frame_svg(
        points,
        panels,
        table_z=float(measured["table_z"][frame]),
        svg_id="first-frame-svg",
        label=f"real scraper episode {episode} frame {frame - lo}: aligned, sim-only and the truth",
    )
    return svg, episode, frame - lo


def _frame_block(svg: str, episode: int, frame: int) -> str:
    return (
        f"<h2>One real scraper frame, held out: aligned | sim-only | the truth</h2>{svg}"
        f"<p>Episode {episode}, frame {frame}: contact probability c (colour) and force (red arrows, one scale in "
        f"every panel) on the tool's points, seen side-on with the table dashed; the frame of the evaluation's "
        f'scraper view (<a href="#results">3-D below</a>).</p>'
    )


def view_section(views: Path, name: str, heading: str) -> tuple[str, str] | None:
    """An evaluate stage contact view: the static side view of its panels, and the 3-D figure folded (drawn when
    opened: a WebGL scene costs a context and a second)."""
    path = views / f"{name}.json"
    if not path.is_file():
        return None
    fig = pio.from_json(path.read_text())
    points, panels = panels_of_contact_view(fig)
    svg = frame_svg(points, panels, svg_id=f"{name}-svg", label=heading)
    return heading, (
        f"{svg}<details><summary>interactive 3-D view (WebGL)</summary>{report_figure(fig, div_id=name)}</details>"
    )


def _torque_section(views: Path) -> tuple[str, str] | None:
    path = views / "torque.json"
    if not path.is_file():
        return None
    body = report_figure(pio.from_json(path.read_text()), div_id="torque")
    corr_file = views / "torque_correlation.json"
    if corr_file.is_file():
        corr = json.loads(corr_file.read_text())
        rows = "".join(f"<tr><td>{v}</td><td>{'—' if r is None else f'{r:.3f}'}</td></tr>" for v, r in corr.items())
        body += f"<table><tr><th>variant</th><th>Pearson r</th></tr>{rows}</table>"
    return "Torque implied by the predicted forces vs the tactile wrench (real scrapers)", body


def failing_claims(metrics: dict) -> str:
    """The paper's orderings that fail here, each with its effect and interval (the full table is in Results)."""
    items = []
    for o in ORDERINGS:
        if metrics.get(f"orderings.{o.key}.holds") == 0.0:
            e, lo, hi = (metrics.get(f"orderings.{o.key}.{k}") for k in ("effect", "effect_lo", "effect_hi"))
            eff = f": effect {e:+.3f} [{lo:+.3f}, {hi:+.3f}]" if None not in (e, lo, hi) else ""
            items.append(f"<li>{html.escape(o.claim)} ({o.split}, {o.metric}){eff}</li>")
    return (
        (
            "<p>The paper's orderings that fail on this run (effect in the claimed direction, 95 % interval; "
            "docs/benchmark.md reads them one by one):</p><ul>" + "".join(items) + "</ul>"
        )
        if items
        else "<p>Every one of the paper's orderings holds on this run.</p>"
    )


def run(ctx: StageContext) -> None:
    metrics = ctx.read_json("eval_metrics")
    tables = folded_markdown(ctx.read_text("eval_tables"))
    views = ctx.read_dir("eval_views")
    curves = {v: ctx.read_variant_json("curves", v)["curves"] for v in VARIANTS}
    cal = ctx.read_json("calibration")
    diagnosis = ctx.read_json("diagnose")
    try:
        loop_steps = load_loop(ctx.root / LOOP)["steps"]
    except ValueError as exc:
        raise UserError(str(exc)) from None
    loop_rows = step_table(loop_steps) if loop_steps else []
    frame = None
    if len(rows := scraper_rows(ctx.read("eval_frames"))):
        oracle = ctx.read("oracle")
        truth, truth_name = (
            (oracle, "truth (oracle)") if oracle.attrs.get("available") else (ctx.read("real_labels"), "pseudo-GT")
        )
        models = {v: ctx.read_variant_dir("model", v) for v in FRAME_VARIANTS}
        rngs = {v: ctx.rng("frame") for v in FRAME_VARIANTS}  # the same environment points for each model
        frame = scraper_frame(
            rows,
            truth,
            truth_name,
            ctx.read("measured"),
            marker_calibration(cal, ctx.params.train),
            models,
            ctx.section_as(TrainParams),
            rngs,
        )
    frame_html = _frame_block(*frame) if frame else "<p>No real scraper frame was scored.</p>"
    answer = first_screen(metrics, VARIANTS, diagnosis, frame_html, loop_rows)

    orderings = [(h, b) for h, b in tables if h.startswith("The paper's orderings")]
    near = [(h, b) for h, b in tables if h == NEAR_SURFACE_HEADING]
    results = [
        *orderings,
        *near,
        *(
            s
            for s in [
                view_section(
                    views, "scraper-contact", "The real scraper frame in 3-D: aligned's prediction | the truth"
                ),
                _torque_section(views),
            ]
            if s
        ),
    ]
    fails = [
        ("The claims that fail", failing_claims(metrics)),
        *(
            s
            for s in (
                view_section(
                    views,
                    "crayon-contact",
                    "A real crayon frame (the class unseen in real training): aligned | the truth",
                ),
                view_section(views, "peeler-contact", "A real peeler frame (qualitative): aligned | the truth"),
            )
            if s
        ),
    ]
    diagnosis_sections = diagnose_sections(diagnosis, ctx.read_dir("diagnose_plots"))
    if (loop := loop_section(loop_rows)) is not None:
        diagnosis_sections.append(loop)
    fields = [s for s in [fields_section(ctx.read("fields_measured"))] if s]
    fields += [
        (
            "The semantic field: part IoU and mIoU (stage semantic, docs/semantic.md)",
            markdown_to_html("\n".join(semantic_table(ctx.read_json("semantic_metrics")))),
        ),
        (
            "Crayon side: which end to approach (stage crayon-side, docs/crayon-side.md)",
            markdown_to_html("\n".join([*crayon_side_table(ctx.read_json("crayon_side_metrics")), CRAYON_NOTE])),
        ),
    ]
    policy = policy_sections(
        ctx.read_json("policy_metrics"), ctx.read_json("policy_trials"), ctx.read_json("policy_demo_metrics")
    )
    quality = [
        (
            "Calibration",
            f"<p>gain {cal['gain']:.4f} (scale {cal['scale']:.4f}), R² {cal['fit']['r2']:.4f}; "
            f"loading/unloading gap {cal['loading_unloading_gap']['mean_abs_relative']:.1%}</p>",
        )
    ]
    if implausible := sim_episodes_html(ctx.read("dynamics")):
        quality.append(("Simulated episodes left out", implausible))
    if findings := findings_html(diagnosis):
        quality.append(("What no sensor effect models: the rest field, the recorded pose, the geometry", findings))
    quality.append(
        ("Training curves", report_figure(curves_figure(curves, title="training loss per epoch"), div_id="curves"))
    )
    chapters = [
        Chapter(
            "results",
            "Results",
            "Does the contact field work on real data, and how does it compare with the paper's Tables I–II?",
            tuple(results),
        ),
        Chapter("fails", "Where it fails", "Which of the paper's claims fail here, and on which tools?", tuple(fails)),
        Chapter(
            "diagnosis",
            "The diagnosis and the loop",
            "What does the sensor model miss, and did adding it help?",
            tuple(diagnosis_sections),
        ),
        Chapter(
            "fields",
            "The SCField and the semantic field",
            "What does a policy get: the exported field, the parts, and the crayon-side decision they drive?",
            tuple(fields),
        ),
        Chapter(
            "policy",
            "The policy half: SCFields in closed loop",
            "Does a better contact field make a better robot: the paper's Tables III–V (docs/policy.md)?",
            tuple(policy),
        ),
        Chapter(
            "quality",
            "Calibration and data quality",
            "Can the measurements and the training be trusted?",
            tuple(quality),
        ),
        Chapter(
            "tables",
            "The full tables",
            "Every variant, metric and split with intervals and paired tests "
            "(evaluate's tables.md); one click opens a table.",
            tuple(tables),
            folded=True,
        ),
    ]
    ctx.output_file("report").write_text(render_report("SCF contact-field report", answer, chapters))
