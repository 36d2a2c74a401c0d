"""Stage `evaluate`: every trained variant on the four splits, against the pseudo-GT and the oracle.

Metrics and conventions are those of learning/evaluation.py (F1 NaN where nothing is scored; every F1 n/a
for a variant without a probability head, decided from `Variant.use_prob`). `f1_cal` thresholds each
model's prediction at the `threshold` its training stage wrote into models/<variant>/config.json (0.5,
flagged in the tables, when a model has none). metrics.json keys: `{split}.{variant}.{metric}` (and
`{metric}_oracle` against the world's oracle), and for every variant but the reference
`{split}.{variant}.{metric}[_oracle].diff`, `.diff_lo`, `.diff_hi`, `.p`: the difference to `aligned`, its
bootstrap interval and the paired p-value; null where not finite. `orderings.{key}.{effect,effect_lo,effect_hi,
p,ratio,holds}`: the paper's orderings (learning/orderings.py), on the oracle where the world has one.
`{split}.frames`, `{split}.frames_without_pseudo_label`: the split's drawn frames, and how many of them the
pseudo-labeller gave no valid label. The draw does not look at the labels: the oracle scores every drawn frame,
the pseudo-GT table only those with a valid label, and says how many it leaves out.

Near-surface frames (learning/near_surface.py): each scored split (not the peelers) is cut by the tool's clearance
as the rig sees it — real: the recorded tool points above the recorded table; sim: the signed distances of
label-prob — into the frames within `evaluate.near_surface_band` of the surface and the rest, each scored against
the truth the orderings use (the oracle where the world has one): `{split}.near_surface.*` and
`{split}.far_surface.*` (`.frames`, `.episodes`, `.base_rate{suffix}`, `.contact_frames{suffix}`, and every
variant's metrics and comparisons as above), `near_surface.band` the band they were cut at.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from learning.clouds import Augment, Sample, index_samples, iterate_batches
from learning.ensemble import network
from learning.evaluation import METRICS, FrameScores, compare, flat_metrics, frame_scores
from learning.label_quality import label_scores
from learning.metrics import f1_from_counts, torque_correlation, torque_from_forces
from learning.model_dir import ModelConfig, ModelDirError, chosen_thresholds, load_weights
from learning.near_surface import SUBSETS, near_surface_mask, sdf_clearance, surface_metrics, table_clearance
from learning.orderings import ORDERINGS, judge_ordering
from learning.pointnet2 import NetConfig
from learning.predict import EVALUATE_STREAMS
from learning.samples import FrameInputs, compose_sample
from learning.train import predict_batches
from learning.variants import VARIANTS
from physics.labels import place_points_per_frame
from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.registry import VARIANTS as VARIANT_ORDER
from pipeline.store import Artifact
from report.figures import contact_view, torque_figure
from report.html import standalone_html
from report.tables import NA, eval_table, near_surface_table, orderings_table, threshold_notes
from schemas.evaluation import SPLITS
from schemas.params import Params, TrainParams
from schemas.params.evaluate import EvaluateParams
from stages.datasets import (
    SIM_INPUTS,
    Source,
    check_model_calibration,
    draw_frames,
    marker_calibration,
    real_source,
    sim_source,
    splits,
)

#: one variant's predictions on frames: (variant name, frames, clouds indexed by size) -> (prob, force)
Predictor = Callable[[str, list[FrameInputs], dict[int, list[Sample]]], tuple[np.ndarray, np.ndarray]]

#: the stage's random streams (ctx.rng): scf predict's, and the near-surface split's bootstrap (i: the split's place)
RNG_STREAMS = {**EVALUATE_STREAMS, "near-surface": 400}
REFERENCE = "aligned"
#: the variants of the near-surface summary table, and the contrast it states (touch: aligned − no-tactile)
NEAR_SHOWN = ("aligned", "no-tactile", "sim-only", "real-only")
TOUCH = ("aligned", "no-tactile")
#: the per-frame rows of eval_frames.zarr (schemas/evaluation.py), in its order
ROWS = (
    "split",
    "variant",
    "frame",
    "episode",
    "f1",
    "force_sq_err",
    "f1_oracle",
    "force_sq_err_oracle",
    "counts",
    "counts_cal",
    "force_gt_sq",
    "points",
    "near_surface",
)


def _predict(
    model_dir: Path,
    config: ModelConfig,
    frames: list[FrameInputs],
    indexed: dict[int, list[Sample]],
    rng: np.random.Generator,
    train: TrainParams,
    batch: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Predictions of one variant's checkpoint on the frames, their environment points drawn from rng.

    The environment points of a frame are the same for every variant (the rng restarts), so clouds of
    the same size share their indices: `indexed` caches them per cloud size across the variants.
    """
    variant = config.variant
    net = variant.net_config(NetConfig())
    model = network(net, config.members)
    model.load_state_dict(load_weights(model_dir))
    reference = config.tactile_reference  # the tactile reference the model was trained with
    samples = [
        compose_sample(f, variant, rng, Augment.none(), train.env_points, train.env_radius, reference) for f in frames
    ]
    size = samples[0].xyz.shape[0] if samples else 0
    if size not in indexed:
        indexed[size] = index_samples(samples, net)
    samples = [replace(s, indices=c.indices) for s, c in zip(samples, indexed[size], strict=True)]
    prob, force = predict_batches(model, iterate_batches(samples, batch))
    return prob[:, : net.n_tool], force[:, : net.n_tool]


def _split_frames(
    sim: Source, real: Source, params: Params, rng: Callable[[int], np.random.Generator]
) -> dict[str, tuple[Source, np.ndarray]]:
    """Each split's source and frames: up to evaluate.frames of its episodes' frames, drawn by rng(its place) from
    all of them, whether the pseudo-labeller gave a frame a valid label or not (the oracle scores every one)."""
    s_sim, s_real = splits(sim, params), splits(real, params)
    chosen = {"sim": (sim, s_sim["test"]), **{k: (real, s_real[k]) for k in SPLITS[1:]}}
    return {
        name: (src, draw_frames(rng(i), src.frames_of(episodes, labelled_only=False), params.evaluate.frames))
        for i, (name, (src, episodes)) in enumerate(chosen.items())
    }


TITLES = {
    "sim": "Table I · sim — held-out sim tools (architecture validation)",
    "real_scraper": "Table II · real_scraper — seen class: held-out episodes and heights",
    "real_crayon": "Table II · real_crayon — the class unseen in real training",
}


def _model_config(name: str, model_dir: Path) -> ModelConfig:
    """The config.json beside a trained variant's weights."""
    try:
        config = ModelConfig.read(model_dir)
    except ModelDirError as exc:
        raise UserError(f"evaluate: models/{name}: {exc}") from None
    if config.variant.name != name:
        raise UserError(
            f"evaluate: models/{name}: config.json: variant.name: expected {name!r}, found {config.variant.name!r}"
        )
    return config


def _header(p: EvaluateParams, threshold_header: str) -> list[str]:
    """The top of tables.md: what a cell and a paired row mean, then the variants' decision thresholds."""
    return [
        "# Contact-field evaluation",
        "",
        f"Each cell: value [{p.level:.0%} bootstrap interval over episodes, {p.bootstrap} draws]. Below each"
        f" table, every variant paired against `{REFERENCE}` over the same draws (the paper's appendix table):"
        f" the difference variant − {REFERENCE}, its interval and the two-sided bootstrap p-value. f1: F1 of"
        f" contact at c >= 0.5, aggregate; f1_frame: its mean per frame; f1_cal: aggregate F1 with the"
        f" prediction at the model's decision threshold (chosen on training frames for the best F1), the"
        f" truth at c >= 0.5; an F1 is {NA} where nothing is scored (no contact on either side, or no"
        f" probability head). force MSE in N^2 per point; normalized by the mean squared ground-truth force.",
        "",
        threshold_header,
        "",
    ]


def _score_split(
    predictor: Predictor,
    split: str,
    si: int,
    src: Source,
    frames: np.ndarray,
    oracle: Artifact | None,
    thresholds: dict[str, tuple[float | None, bool]],
    rows: dict[str, list[np.ndarray]],
    views: Views,
    near: np.ndarray | None,
) -> tuple[dict[str, FrameScores], dict[str, FrameScores]]:
    """Every variant's scores on one split's frames: against the pseudo-GT on the frames with a valid label
    (`src.usable`), against the oracle (when given) on every frame; rows and views grow (the pseudo-GT columns
    NaN on a frame without a valid label; near_surface -1 where the split is not cut, `near` None)."""
    inputs = src.inputs(frames)
    valid = src.usable[frames]
    gt_prob = np.stack([f.prob for f in inputs])[valid]
    gt_force = np.stack([f.force for f in inputs])[valid]
    if oracle is not None:
        o_prob = oracle.array("prob").get_orthogonal_selection((frames,))
        o_force = oracle.array("force").get_orthogonal_selection((frames,))
    scores: dict[str, FrameScores] = {}
    indexed: dict[int, list[Sample]] = {}  # clouds of this split by size, indexed once for every variant
    scores_oracle: dict[str, FrameScores] = {}
    for vi, name in enumerate(VARIANT_ORDER):
        prob, force = predictor(name, inputs, indexed)
        views.collect(
            split, name, src, frames, inputs, prob, force, (o_prob, o_force) if oracle is not None else None, valid
        )
        scored = prob if VARIANTS[name].use_prob else None  # no head trained: nothing to score
        cal = thresholds[name][0]
        scores[name] = frame_scores(
            None if scored is None else scored[valid], gt_prob, force[valid], gt_force, cal_threshold=cal
        )
        if oracle is not None:
            scores_oracle[name] = frame_scores(scored, o_prob, force, o_force, cal_threshold=cal)
        s, so = scores[name], scores_oracle.get(name)
        rows["split"].append(np.full(len(frames), si))
        rows["variant"].append(np.full(len(frames), vi))
        rows["frame"].append(frames)
        rows["episode"].append(src.episode[frames])
        rows["f1"].append(_on_valid(f1_from_counts(s.tp, s.fp, s.fn), valid))
        rows["force_sq_err"].append(_on_valid(s.sq_err, valid))
        rows["f1_oracle"].append(f1_from_counts(so.tp, so.fp, so.fn) if so else np.full(len(frames), np.nan))
        rows["force_sq_err_oracle"].append(so.sq_err if so else np.full(len(frames), np.nan))
        counts = (  # against the truth the tables use
            np.stack([so.tp, so.fp, so.fn], axis=1) if so else _on_valid(np.stack([s.tp, s.fp, s.fn], axis=1), valid)
        )
        rows["counts"].append(counts)
        # the rest of the FrameScores against that truth: a run's orderings rebuilt from its rows (`scf seeds`)
        truth = (
            so if so else replace(s, **{k: _on_valid(getattr(s, k), valid) for k in FrameScores.__dataclass_fields__})
        )
        rows["counts_cal"].append(np.stack([truth.tp_cal, truth.fp_cal, truth.fn_cal], axis=1))
        rows["force_gt_sq"].append(truth.gt_sq)
        rows["points"].append(truth.points)
        rows["near_surface"].append(np.full(len(frames), -1, np.int8) if near is None else near.astype(np.int8))
    return scores, scores_oracle


def _clearance(src: Source, frames: np.ndarray, measured: Artifact, label_prob: Artifact) -> np.ndarray:
    """(frames,) the tool's clearance as the side's own geometry gives it: a rig's recorded tool points above its
    recorded table (per frame, as the pseudo-labeller reads it); the simulator's exact signed distances."""
    if src.kind == "sim":
        return sdf_clearance(label_prob.array("sdf").get_orthogonal_selection((frames,)))
    points = place_points_per_frame(src.points_tool, src.tool[frames], src.tool_pose[frames])
    return table_clearance(points, measured.numpy("table_z")[frames])


def _on_valid(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per-frame values of the valid frames spread back over every frame, NaN where a frame has no valid label."""
    out = np.full((len(valid), *values.shape[1:]), np.nan)
    out[valid] = values
    return out


def pseudo_label_scores(split: str, src: Source, frames: np.ndarray, oracle: Artifact) -> dict[str, float]:
    """The pseudo-labels' own F1 and force nMSE against the oracle on a split's evaluated frames with a valid label:
    what the real targets the aligned models learn are worth (which label-real, blind to the oracle, cannot say)."""
    inputs = src.inputs(frames)
    est = label_scores(
        np.stack([f.prob for f in inputs]),
        np.stack([f.force for f in inputs]),
        oracle.array("prob").get_orthogonal_selection((frames,)),
        oracle.array("force").get_orthogonal_selection((frames,)),
    )
    return {f"{split}.pseudo_labels.{m}_oracle": v for m, v in est.items()}


def pseudo_label_note(frames: int, without: int, oracle: bool) -> str:
    """The line under a real split's pseudo-GT table: how many of its frames it scores, and why not the rest."""
    left = (
        f"{without} of the {frames} frames have no valid pseudo-label and are left out of this table"
        if without
        else f"all {frames} frames have a valid pseudo-label"
    )
    return f"Frames: {left}" + (f"; the oracle's table scores all {frames}." if oracle else ".")


def run(ctx: StageContext) -> None:
    p = ctx.section_as(EvaluateParams)
    torch.manual_seed(ctx.seed)
    sim = sim_source(*map(ctx.read, SIM_INPUTS))
    measured = ctx.read("measured")
    markers = marker_calibration(ctx.read_json("calibration"), ctx.params.train)
    real = real_source(measured, ctx.read("real_labels"), markers)
    oracle = ctx.read("oracle")
    has_oracle = bool(oracle.attrs.get("available"))
    metrics: dict[str, float] = {}
    dirs = {name: ctx.read_variant_dir("model", name) for name in VARIANT_ORDER}
    configs = {name: _model_config(name, d) for name, d in dirs.items()}
    for name, config in configs.items():
        check_model_calibration(config, markers, f"evaluate: models/{name}")
    thresholds = {name: configs[name].decision_threshold for name in VARIANT_ORDER}

    def predictor(name: str, inputs: list[FrameInputs], indexed: dict[int, list[Sample]]) -> tuple[np.ndarray, ...]:
        return _predict(dirs[name], configs[name], inputs, indexed, ctx.rng("clouds"), ctx.params.train, p.batch)

    header, labels, notes = threshold_notes(
        thresholds, {name: chosen_thresholds(configs[name]) for name in VARIANT_ORDER}
    )
    tables = _header(p, header)
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ROWS}
    views = Views()
    judged: dict[str, tuple[dict[str, FrameScores], np.ndarray]] = {}  # what the orderings are tested on
    near_tables: list[str] = []
    metrics["near_surface.band"] = p.near_surface_band
    for si, (split, (src, frames)) in enumerate(
        _split_frames(sim, real, ctx.params, lambda i: ctx.rng("split-frames", i)).items()
    ):
        if not len(frames):
            continue
        use_oracle = has_oracle and src.kind == "real"
        near = (  # the peelers are qualitative: not cut (the table is not their surface)
            None
            if split == "real_peeler"
            else near_surface_mask(_clearance(src, frames, measured, ctx.read("label_prob")), p.near_surface_band)
        )
        scores, scores_oracle = _score_split(
            predictor, split, si, src, frames, oracle if use_oracle else None, thresholds, rows, views, near
        )
        if near is None:
            continue  # qualitative: no pseudo-GT metric (the heuristic knows no carrot), views only
        valid = src.usable[frames]
        episode = src.episode[frames]
        if scores_oracle or valid.any():
            judged[split] = (scores_oracle, episode) if scores_oracle else (scores, episode[valid])
            suffix = "_oracle" if scores_oracle else ""
            cut, cut_results = surface_metrics(
                split,
                *judged[split],
                near if scores_oracle else near[valid],
                suffix,
                REFERENCE,
                p.bootstrap,
                ctx.rng("near-surface", si),
                p.level,
            )
            metrics.update(cut)
            for subset, res in cut_results.items():
                against = " (against the world's oracle)" if suffix else ""
                title = f"{TITLES[split]} · {subset.replace('_', '-')} frames{against}"
                near_tables += eval_table(title, res, METRICS, REFERENCE, p.bootstrap, labels)
        quality = pseudo_label_scores(split, src, frames[valid], oracle) if use_oracle and valid.any() else {}
        metrics.update(quality)
        metrics[f"{split}.frames"] = float(len(frames))
        metrics[f"{split}.frames_without_pseudo_label"] = float(np.sum(~valid))
        for suffix, sc, ep in (("", scores, episode[valid]), ("_oracle", scores_oracle, episode)):
            if not sc or not len(ep):
                continue
            res = compare(sc, ep, REFERENCE, p.bootstrap, ctx.rng("bootstrap", si), p.level)
            against = (
                " (against the world's oracle)" if suffix else " (against the pseudo-GT)" if split != "sim" else ""
            )
            split_notes = list(notes)
            if src.kind == "real" and not suffix:
                split_notes.append(pseudo_label_note(len(frames), int(np.sum(~valid)), bool(scores_oracle)))
            if quality and suffix:
                split_notes.append(
                    f"The pseudo-labels themselves against the oracle, on the {int(valid.sum())} frames they label: "
                    f"F1 {quality[f'{split}.pseudo_labels.f1_oracle']:.3f}, force nMSE "
                    f"{quality[f'{split}.pseudo_labels.force_nmse_oracle']:.3f}."
                )
            tables += eval_table(TITLES[split] + against, res, METRICS, REFERENCE, p.bootstrap, labels, split_notes)
            metrics.update(flat_metrics(split, res, suffix, REFERENCE))
    results = [
        judge_ordering(o, *judged[o.split], p.bootstrap, ctx.rng("orderings", i), p.level)
        for i, o in enumerate(ORDERINGS)
        if o.split in judged
    ]
    tables += orderings_table(results, p.bootstrap)
    tables += near_surface_table(metrics, list(judged), SUBSETS, NEAR_SHOWN, TOUCH, p.bootstrap)
    tables += near_tables
    for r in results:
        for k in ("effect", "effect_lo", "effect_hi", "p", "ratio"):
            metrics[f"orderings.{r['key']}.{k}"] = r.get(k, float("nan"))
        metrics[f"orderings.{r['key']}.holds"] = (
            float(r["verdict"] == "holds") if r["verdict"] != "n/a" else float("nan")
        )
    ctx.write_json(
        "eval_metrics", {k: (None if not np.isfinite(v) else round(v, 6)) for k, v in sorted(metrics.items())}
    )
    ctx.output_file("eval_tables").write_text("\n".join(tables) + "\n")
    w = ctx.writer("eval_frames")
    for name, parts in rows.items():
        w.write(name, np.concatenate(parts))
    w.set_attrs(split_names=list(SPLITS), variant_names=list(VARIANT_ORDER))
    write_views(ctx.output_dir("eval_views"), views)


class Views:
    """What the views need, gathered while scoring: torque pairs per variant, one frame per category."""

    def __init__(self) -> None:
        self.torque: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.frames: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

    def collect(
        self,
        split: str,
        variant: str,
        src: Source,
        frames: np.ndarray,
        inputs: list[FrameInputs],
        prob: np.ndarray,
        force: np.ndarray,
        oracle: tuple[np.ndarray, np.ndarray] | None,
        valid: np.ndarray,
    ) -> None:
        points = np.stack([f.tool_points for f in inputs])
        if split == "real_scraper":
            ref = src.labels.array("wrench_tac").get_orthogonal_selection((frames,))[:, 3:]
            self.torque[variant] = (torque_from_forces(points, force, src.hand_pose[frames]), ref)
        category = {"real_scraper": "scraper", "real_crayon": "crayon", "real_peeler": "peeler"}.get(split)
        if variant == REFERENCE and category:
            # the frame with the most contact in the ground truth shows the field best (a pseudo-label only if valid)
            gt_prob, gt_force = (
                oracle
                if oracle is not None
                else (np.stack([f.prob for f in inputs]), np.stack([f.force for f in inputs]))
            )
            shown = valid | (oracle is not None) | (not valid.any())
            k = int(np.argmax(np.where(shown, gt_prob.sum(1), -1.0)))
            self.frames[category] = (points[k], prob[k], force[k], gt_prob[k], gt_force[k])


def write_views(out: Path, views: Views) -> None:
    """Each view as a standalone offline HTML page and as plotly JSON (for the report to embed)."""
    figures = {
        f"{cat}-contact": contact_view(*arrays, title=f"{cat}: {REFERENCE} prediction | ground truth")
        for cat, arrays in views.frames.items()
    }
    if views.torque:
        figures["torque"] = torque_figure(
            views.torque, title="torque of the predicted forces vs the tactile wrench (real scrapers)"
        )
    for name, fig in sorted(figures.items()):
        (out / f"{name}.html").write_text(standalone_html(fig, name))
        (out / f"{name}.json").write_text(fig.to_json())
    correlations = {
        v: (r if np.isfinite(r := torque_correlation(*pair)) else None) for v, pair in sorted(views.torque.items())
    }
    (out / "torque_correlation.json").write_text(json.dumps(correlations, indent=2, sort_keys=True) + "\n")
