"""Stage `evaluate`: every trained variant on the four splits, against the pseudo-GT and the oracle."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from learning.data import Augment, iterate_batches
from learning.evaluation import METRICS, FrameScores, compare, frame_scores
from learning.pointnet2 import ContactFieldNet, NetConfig
from learning.report import contact_view, standalone_html, torque_correlation, torque_figure, torque_from_forces
from learning.samples import FrameInputs, build_sample
from learning.train import load_checkpoint, predict
from learning.variants import VARIANTS, Variant
from pipeline.context import StageContext
from pipeline.registry import VARIANTS as VARIANT_ORDER
from schemas.evaluation import SPLITS
from stages.datasets import Source, pick, real_source, sim_source, splits

REFERENCE = "aligned"


def _predict(ctx: StageContext, variant: Variant, frames: list[FrameInputs]) -> tuple[np.ndarray, np.ndarray]:
    net = variant.net_config(NetConfig())
    model = ContactFieldNet(net)
    model.load_state_dict(load_checkpoint(ctx.read_variant_dir("model", variant.name) / "weights.pt"))
    rng = ctx.rng(7)  # the environment points of a frame are the same for every variant
    samples = [build_sample(f, variant, rng, Augment.none(), net, ctx.params.train.env_points,
                            ctx.params.train.env_radius) for f in frames]
    prob, force = predict(model, iterate_batches(samples, ctx.section.batch))
    return prob[:, : net.n_tool], force[:, : net.n_tool]


def _split_frames(ctx: StageContext, sim: Source, real: Source) -> dict[str, tuple[Source, np.ndarray]]:
    s_sim, s_real = splits(ctx, sim), splits(ctx, real)
    chosen = {"sim": (sim, s_sim["test"]), **{k: (real, s_real[k]) for k in SPLITS[1:]}}
    out = {}
    for i, (name, (src, episodes)) in enumerate(chosen.items()):
        candidates = src.frames_of(episodes) if name != "real_peeler" else np.flatnonzero(np.isin(src.episode, episodes))
        out[name] = (src, pick(ctx.rng(100 + i), candidates, ctx.section.frames))
    return out


TITLES = {
    "sim": "Table I · sim — held-out sim tools (architecture validation)",
    "real_scraper": "Table II · real_scraper — seen class: held-out episodes and heights",
    "real_crayon": "Table II · real_crayon — the class unseen in real training",
}


def _table(results: dict[str, dict], split: str, suffix: str) -> list[str]:
    against = " (against the world's oracle)" if suffix else " (against the pseudo-GT)" if split != "sim" else ""
    rows = [f"### {TITLES[split]}{against}", "",
            "| variant | " + " | ".join(METRICS) + " | p vs aligned (f1, force_mse) |", "|---" * (len(METRICS) + 2) + "|"]
    for v, m in results.items():
        cells = [f"{m[k]['value']:.3f} [{m[k]['lo']:.3f}, {m[k]['hi']:.3f}]" for k in METRICS]
        p = "—" if v == REFERENCE else f"{m['f1']['p']:.3f}, {m['force_mse']['p']:.3f}"
        rows.append(f"| {v} | " + " | ".join(cells) + f" | {p} |")
    return rows + [""]


def run(ctx: StageContext) -> None:
    p = ctx.section
    torch.manual_seed(ctx.seed)
    sim, real = sim_source(ctx), real_source(ctx)
    oracle = ctx.read("oracle")
    has_oracle = bool(oracle.attrs.get("available"))
    metrics: dict[str, float] = {}
    tables = ["# Contact-field evaluation", "",
              f"Each cell: value [{p.level:.0%} bootstrap interval over episodes, {p.bootstrap} draws]; the last column"
              f" holds the paired bootstrap p-values against `{REFERENCE}` (the seed's appendix table). F1 of contact"
              f" at c >= 0.5, aggregate and mean per frame; force MSE in N^2 per point; normalized by the mean"
              f" squared ground-truth force.", ""]
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("split", "variant", "frame", "episode", "f1", "force_sq_err",
                                                          "f1_oracle", "force_sq_err_oracle")}
    views = Views()
    for si, (split, (src, frames)) in enumerate(_split_frames(ctx, sim, real).items()):
        if not len(frames):
            continue
        inputs = src.inputs(frames)
        gt_prob = np.stack([f.prob for f in inputs])
        gt_force = np.stack([f.force for f in inputs])
        use_oracle = has_oracle and src.kind == "real"
        if use_oracle:
            o_prob = oracle.array("prob").get_orthogonal_selection((frames,))
            o_force = oracle.array("force").get_orthogonal_selection((frames,))
        scores: dict[str, FrameScores] = {}
        scores_oracle: dict[str, FrameScores] = {}
        for vi, name in enumerate(VARIANT_ORDER):
            prob, force = _predict(ctx, VARIANTS[name], inputs)
            views.collect(split, name, src, frames, inputs, prob, force,
                          (o_prob, o_force) if use_oracle else None)
            scores[name] = frame_scores(prob, gt_prob, force, gt_force)
            if use_oracle:
                scores_oracle[name] = frame_scores(prob, o_prob, force, o_force)
            s, so = scores[name], scores_oracle.get(name)
            rows["split"].append(np.full(len(frames), si))
            rows["variant"].append(np.full(len(frames), vi))
            rows["frame"].append(frames)
            rows["episode"].append(src.episode[frames])
            rows["f1"].append(_f1(s))
            rows["force_sq_err"].append(s.sq_err)
            rows["f1_oracle"].append(_f1(so) if so else np.full(len(frames), np.nan))
            rows["force_sq_err_oracle"].append(so.sq_err if so else np.full(len(frames), np.nan))
        if split == "real_peeler":
            continue  # qualitative: no pseudo-GT metric (the heuristic knows no carrot), views only
        for suffix, sc in (("", scores), ("_oracle", scores_oracle)):
            if not sc:
                continue
            res = compare(sc, src.episode[frames], REFERENCE, p.bootstrap, ctx.rng(200 + si), p.level)
            tables += _table(res, split, suffix)
            for v, m in res.items():
                for k in METRICS:
                    metrics[f"{split}.{v}.{k}{suffix}"] = m[k]["value"]
    ctx.write_json("eval_metrics", {k: (None if not np.isfinite(v) else round(v, 6)) for k, v in sorted(metrics.items())})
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

    def collect(self, split: str, variant: str, src: Source, frames: np.ndarray, inputs: list[FrameInputs],
                prob: np.ndarray, force: np.ndarray, oracle: tuple[np.ndarray, np.ndarray] | None) -> None:
        points = np.stack([f.tool_points for f in inputs])
        if split == "real_scraper":
            ref = src.labels.array("wrench_tac").get_orthogonal_selection((frames,))[:, 3:]
            self.torque[variant] = (torque_from_forces(points, force, src.hand_pose[frames]), ref)
        category = {"real_scraper": "scraper", "real_crayon": "crayon", "real_peeler": "peeler"}.get(split)
        if variant == REFERENCE and category:
            # the frame with the most contact in the ground truth shows the field best
            gt_prob, gt_force = oracle if oracle is not None else (np.stack([f.prob for f in inputs]),
                                                                   np.stack([f.force for f in inputs]))
            k = int(np.argmax(gt_prob.sum(1)))
            self.frames[category] = (points[k], prob[k], force[k], gt_prob[k], gt_force[k])


def write_views(out: Path, views: Views) -> None:
    """Each view as a standalone offline HTML page and as plotly JSON (for the report to embed)."""
    figures = {f"{cat}-contact": contact_view(*arrays, title=f"{cat}: {REFERENCE} prediction | ground truth")
               for cat, arrays in views.frames.items()}
    if views.torque:
        figures["torque"] = torque_figure(views.torque, title="torque of the predicted forces vs the tactile wrench (real scrapers)")
    for name, fig in sorted(figures.items()):
        (out / f"{name}.html").write_text(standalone_html(fig, name))
        (out / f"{name}.json").write_text(fig.to_json())
    correlations = {v: (r if np.isfinite(r := torque_correlation(*pair)) else None) for v, pair in sorted(views.torque.items())}
    (out / "torque_correlation.json").write_text(json.dumps(correlations, indent=2, sort_keys=True) + "\n")


def _f1(s: FrameScores) -> np.ndarray:
    d = 2 * s.tp + s.fp + s.fn
    return np.divide(2 * s.tp, d, out=np.full_like(d, np.nan), where=d > 0)
