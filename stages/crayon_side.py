"""Stage `crayon-side`: which end of a crayon to approach, decided from its scan with and without the semantic
field (the paper's crayon picking experiment, its directional accuracy). Two policies trained alike on the
scans of a few training crayons, scored on new crayons from the generator's ranges (`seen`) and on crayons
with tips outside them (`sharp`, `blunt`; pooled as `unseen`): accuracy, 95 % Wilson intervals, Fisher's exact
test. docs/crayon-side.md."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from learning.crayon_side import (
    PolicyConfig,
    ScanConfig,
    Scans,
    crayons,
    decide,
    disjoint_tip_dims,
    oracle_side,
    policy_inputs,
    scan,
    train_policy,
)
from learning.semantic import ToolClouds, load_segmentation, predict_parts
from learning.semantic_data import BUILT_IN
from learning.train import torch_threads
from physics.stats import fisher_p, wilson_interval
from physics.tools import CATEGORY_PARTS, PART_NAMES
from pipeline.context import StageContext
from pipeline.errors import UserError
from schemas.base import config_from
from schemas.params import CrayonSideParams, ToolsParams
from schemas.params.tools import CrayonDims

#: the stage's random streams (ctx.rng(name)): each split's crayons and scans, the policies' batches
RNG_STREAMS = {
    "train_crayons": 0,
    "seen_crayons": 1,
    "sharp_crayons": 2,
    "train_scans": 3,
    "seen_scans": 4,
    "sharp_scans": 5,
    "policy": 6,
    "blunt_crayons": 7,
    "blunt_scans": 8,
}
#: the scored splits: new crayons from tools.crayon's ranges, and two unseen tip shapes (pooled as `unseen`)
SPLITS = ("seen", "sharp", "blunt")
UNSEEN = ("sharp", "blunt")
POLICIES = ("semantic", "baseline")
CRAYON_PARTS = [PART_NAMES.index(p) for p in CATEGORY_PARTS["crayon"]]  # body, tip
TIP = PART_NAMES.index("tip")


def run(ctx: StageContext) -> None:
    p = ctx.section_as(CrayonSideParams)
    ranges = _ranges(ctx.params.tools.crayon, p)
    parts, weights = ctx.read("semantic_parts"), ctx.read_file("semantic_model")
    # each split's crayons and scans from streams of their own; both policies from the same `policy` stream
    rngs = {s: (ctx.rng(f"{s}_crayons"), ctx.rng(f"{s}_scans")) for s in ("train", *SPLITS)}
    policy_rngs = {name: ctx.rng("policy") for name in POLICIES}
    with torch_threads(p.threads):
        metrics, trials = _experiment(
            p, ctx.params.tools, ranges, SemanticField(parts.attrs, weights), rngs, policy_rngs, ctx.seed
        )
    ctx.write_json("crayon_side_metrics", metrics)
    ctx.write_json("crayon_side_trials", trials)


def _ranges(crayon: CrayonDims, p: CrayonSideParams) -> dict[str, dict[str, tuple[float, float]]]:
    """The crayon dimension ranges of each split (tools.crayon's for train and seen, `p`'s tips for the unseen
    splits); an unseen split's tips must lie outside the seen ones somewhere."""
    seen = {k: tuple(v) for k, v in crayon.model_dump().items()}
    out = {"train": seen, "seen": seen}
    for split in UNSEEN:
        tips = {k: tuple(v) for k, v in getattr(p, split).model_dump().items()}
        out[split] = {**seen, **tips}
        if not disjoint_tip_dims(out[split], seen):
            raise UserError(
                f"crayon_side.{split}: expected a tip dimension range disjoint from tools.crayon's, "
                "found " + ", ".join(f"{d} {tips[d]} meeting {seen[d]}" for d in tips)
            )
    return out


class SemanticField:
    """The semantic stage's network, run on a scan: each point's crayon part probabilities (body, tip)."""

    def __init__(self, attrs: Mapping[str, Any], weights: Path) -> None:
        """`attrs`: semantic_parts.zarr's (the part names, the feature source); `weights`: the stage's model file."""
        if list(attrs["part_names"]) != list(PART_NAMES):
            raise UserError(
                f"crayon-side: semantic_parts.attrs.part_names: expected {list(PART_NAMES)}, "
                f"found {attrs['part_names']}"
            )
        features = attrs["features"]
        if features["source"] not in BUILT_IN:
            raise UserError(
                f"crayon-side: semantic.features.source: expected one of {', '.join(BUILT_IN)} (the "
                f"stage computes the features of new scans), found {features['source']!r}"
            )
        self.source = BUILT_IN[features["source"]]
        self.model = load_segmentation(weights, self.source.channels, len(PART_NAMES))
        self.allowed = np.array([[p in CATEGORY_PARTS[c] for p in PART_NAMES] for c in CATEGORY_PARTS])
        self.crayon = list(CATEGORY_PARTS).index("crayon")

    def __call__(self, s: Scans) -> np.ndarray:
        clouds = ToolClouds(s.points, s.normals, np.full(len(s.points), self.crayon, np.int64))
        return predict_parts(self.model, clouds, self.allowed, self.source)[..., CRAYON_PARTS]


def _scans(
    ranges: dict[str, tuple[float, float]],
    n_crayons: int,
    per_crayon: int,
    tool_params: ToolsParams,
    cfg: ScanConfig,
    rngs: tuple[np.random.Generator, np.random.Generator],
) -> tuple[Scans, list[dict[str, float]]]:
    """`per_crayon` scans of each of `n_crayons` new crayons (drawn from rngs[0], scanned with rngs[1]); their dims."""
    tools = crayons(ranges, n_crayons, tool_params, rngs[0])
    which = np.repeat(np.arange(n_crayons), per_crayon)
    return scan(tools, which, cfg, rngs[1]), [t.dims for t in tools]


def _tip_iou(prob: np.ndarray, part: np.ndarray) -> float:
    pred, true = prob.argmax(-1) == 1, part == TIP
    return round(float((pred & true).sum() / max(1, (pred | true).sum())), 6)


def _score(correct: np.ndarray) -> dict[str, Any]:
    k, n = int(correct.sum()), len(correct)
    lo, hi = wilson_interval(k, n)
    return {"correct": k, "accuracy": round(k / n, 6), "ci_lo": round(lo, 6), "ci_hi": round(hi, 6)}


def _split_metrics(correct: dict[str, np.ndarray], rule: np.ndarray) -> dict[str, Any]:
    """Both policies' accuracy and Wilson interval, Fisher's p between them, the field's own rule."""
    scores = {k: _score(v) for k, v in correct.items()}
    n = len(rule)
    return {
        "trials": n,
        **scores,
        "fisher_p": round(fisher_p(scores["semantic"]["correct"], n, scores["baseline"]["correct"], n), 6),
        "field_rule": _score(rule),
    }  # the semantic field read directly: tip mass low -> handle high


def _experiment(
    p: CrayonSideParams,
    tool_params: ToolsParams,
    ranges: dict[str, dict[str, tuple[float, float]]],
    field: SemanticField,
    rngs: dict[str, tuple[np.random.Generator, np.random.Generator]],
    policy_rngs: dict[str, np.random.Generator],
    seed: int,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Both policies trained on the training crayons' scans and scored on every split: (metrics, trials)."""
    scan_cfg = config_from(ScanConfig, p)
    train, train_dims = _scans(ranges["train"], p.train_crayons, p.train_poses, tool_params, scan_cfg, rngs["train"])
    train_sem = field(train)
    cfg = config_from(PolicyConfig, p)
    policies, final_loss = {}, {}
    for name, sem in (("semantic", train_sem), ("baseline", None)):
        # the same batches for both: the inputs are the only difference
        policies[name], losses = train_policy(
            policy_inputs(train, sem), train.handle_high, cfg, policy_rngs[name], seed
        )
        final_loss[name] = round(float(np.mean(losses[-5:])), 6)
    metrics: dict[str, Any] = {"train_scans": len(train.handle_high), "final_loss": final_loss}
    trials: dict[str, Any] = {"train_crayons": train_dims}
    outcomes: dict[str, tuple[dict[str, np.ndarray], np.ndarray]] = {}
    for split in SPLITS:
        s, dims = _scans(ranges[split], p.trials, 1, tool_params, scan_cfg, rngs[split])
        sem = field(s)
        logits = {
            "semantic": decide(policies["semantic"], policy_inputs(s, sem)),
            "baseline": decide(policies["baseline"], policy_inputs(s, None)),
        }
        correct = {k: (v > 0) == s.handle_high for k, v in logits.items()}
        outcomes[split] = correct, oracle_side(s.points, sem[..., 1]) == s.handle_high
        metrics[split] = {**_split_metrics(*outcomes[split]), "tip_iou": _tip_iou(sem, s.part)}
        trials[split] = [
            {
                "dims": {k: round(v, 6) for k, v in d.items()},
                "handle_high": bool(h),
                **{k: {"logit": round(float(logits[k][i]), 6), "correct": bool(correct[k][i])} for k in POLICIES},
            }
            for i, (d, h) in enumerate(zip(dims, s.handle_high, strict=True))
        ]
    pooled = {k: np.concatenate([outcomes[u][0][k] for u in UNSEEN]) for k in POLICIES}
    metrics["unseen"] = _split_metrics(pooled, np.concatenate([outcomes[u][1] for u in UNSEEN]))
    return metrics, trials
