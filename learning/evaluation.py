"""Scores of predicted contact fields, with episode-bootstrap intervals and paired tests (paper appendix).

Frames of one episode are correlated, so the unit of resampling is the episode: each bootstrap draw
takes episodes with replacement and recomputes every metric from per-frame sums. The paired test of a
variant against the reference uses the same draws for both, so their difference is resampled jointly:
each comparison reports the difference (variant − reference) on the data, its percentile interval over
those draws and the two-sided bootstrap p-value (two identical models: difference 0, interval [0, 0],
p = 1). One episode alone has no spread to resample: its intervals and p-values are NaN, not a
zero-width interval and p = 0.

Metrics (`METRICS`):
- `f1`: aggregate F1 of contact at c >= 0.5 on both sides (the paper's metric), 2 TP / (2 TP + FP + FN)
  over all points of all frames.
- `f1_cal`: the same with the prediction thresholded at the model's calibrated decision threshold
  (learning/model_dir.py `ModelConfig.decision_threshold`, chosen on training frames); the truth stays at c >= 0.5.
- `f1_frame`: mean of the per-frame F1 (at 0.5) over the frames that have contact on some side.
- `force_mse`, `force_nmse`: as in learning/metrics.py.

The empty case, the same rule as learning/metrics.py: F1 is NaN where neither the prediction nor the
truth has any contact — a frame (left out of `f1_frame`), or a whole pool (`f1`, `f1_cal`; `f1_frame`
when every frame is empty). NaN means "nothing to score", not a score of 1 or 0.

A model without a probability head (`Variant.use_prob` False) has no contact prediction to score:
`frame_scores(None, ...)` gives NaN counts, and every F1 metric, its interval and its comparison is NaN
(n/a in the tables, null in metrics.json).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from learning.metrics import THRESHOLD, confusion, f1_from_counts
from physics.stats import percentile_interval, unit_weights

METRICS = ("f1", "f1_cal", "f1_frame", "force_mse", "force_nmse")
#: the metrics of the contact probability: n/a for a model without a probability head
F1_METRICS = ("f1", "f1_cal", "f1_frame")


@dataclass(frozen=True)
class FrameScores:
    """Per-frame sums: contact counts and squared force errors (N^2). Counts are NaN for a model without
    a probability head."""

    tp: np.ndarray  # prediction and truth at c >= 0.5
    fp: np.ndarray
    fn: np.ndarray
    sq_err: np.ndarray  # sum over points of |f_pred - f_gt|^2
    gt_sq: np.ndarray  # sum over points of |f_gt|^2
    points: np.ndarray  # points per frame
    tp_cal: np.ndarray  # prediction at the calibrated threshold, truth at c >= 0.5
    fp_cal: np.ndarray
    fn_cal: np.ndarray


def frame_scores(
    prob_pred: np.ndarray | None,
    prob_gt: np.ndarray,
    force_pred: np.ndarray,
    force_gt: np.ndarray,
    threshold: float = THRESHOLD,
    cal_threshold: float | None = None,
) -> FrameScores:
    """Scores of (F, T) contact probabilities and (F, T, 3) forces. `threshold` binarizes both sides for
    `f1`; `cal_threshold` (default: `threshold`) binarizes the prediction only for `f1_cal`, the truth
    staying at `threshold`. `prob_pred` None: no probability head, every count NaN."""
    frames = len(force_pred)
    if prob_pred is None:
        tp = fp = fn = tp_cal = fp_cal = fn_cal = np.full(frames, np.nan)
    else:
        tp, fp, fn = (x.astype(float) for x in confusion(prob_pred, prob_gt, threshold, 1))
        cal = threshold if cal_threshold is None else cal_threshold
        tp_cal, fp_cal, fn_cal = (x.astype(float) for x in confusion(prob_pred, prob_gt, cal, 1, threshold))
    return FrameScores(
        tp=tp,
        fp=fp,
        fn=fn,
        sq_err=((force_pred - force_gt) ** 2).sum((1, 2)),
        gt_sq=(force_gt**2).sum((1, 2)),
        points=np.full(frames, float(force_pred.shape[1])),
        tp_cal=tp_cal,
        fp_cal=fp_cal,
        fn_cal=fn_cal,
    )


def subset_scores(s: FrameScores, mask: np.ndarray) -> FrameScores:
    """The scores of the frames where mask (F,) holds, in their order."""
    return FrameScores(**{k: getattr(s, k)[mask] for k in FrameScores.__dataclass_fields__})


def weighted_metrics(s: FrameScores, w: np.ndarray) -> dict[str, np.ndarray]:
    """Metrics under frame weights w (..., F): 1 for the data itself, episode counts for a bootstrap draw."""
    f1 = f1_from_counts(w @ s.tp, w @ s.fp, w @ s.fn)
    f1_cal = f1_from_counts(w @ s.tp_cal, w @ s.fp_cal, w @ s.fn_cal)
    per_frame = f1_from_counts(s.tp, s.fp, s.fn)  # NaN where a frame has no contact on either side
    has = np.isfinite(per_frame)  # frames with contact in the prediction or the truth
    wn = w @ has.astype(float)
    f1_frame = np.divide(w @ np.where(has, per_frame, 0.0), wn, out=np.full_like(wn, np.nan), where=wn > 0)
    n = w @ s.points
    mse = (w @ s.sq_err) / n
    gt = (w @ s.gt_sq) / n
    nmse = np.divide(mse, gt, out=np.full_like(mse, np.nan), where=gt > 0)
    return {"f1": f1, "f1_cal": f1_cal, "f1_frame": f1_frame, "force_mse": mse, "force_nmse": nmse}


def point_estimates(s: FrameScores) -> dict[str, float]:
    return {k: float(v) for k, v in weighted_metrics(s, np.ones(len(s.tp))).items()}


def compare(
    scores: dict[str, FrameScores],
    episode: np.ndarray,
    reference: str,
    draws: int,
    rng: np.random.Generator,
    level: float = 0.95,
) -> dict[str, dict[str, dict[str, float]]]:
    """{variant: {metric: {value, lo, hi, diff, diff_lo, diff_hi, p}}}: the value and its percentile
    interval; against `reference`, the difference variant − reference, its interval and the paired
    two-sided bootstrap p-value, all from the same draws (NaN for the reference itself, and where
    either side is n/a). With a single episode there is nothing to resample: intervals and p are NaN."""
    w = unit_weights(episode, draws, rng)
    if len(np.unique(episode)) < 2:  # every draw is the data itself: no spread to measure, no interval, no p
        w = np.full_like(w, np.nan)
    boot = {v: weighted_metrics(s, w) for v, s in scores.items()}
    est = {v: point_estimates(s) for v, s in scores.items()}
    nan = float("nan")
    out: dict[str, dict[str, dict[str, float]]] = {}
    for v in scores:
        out[v] = {}
        for m in METRICS:
            lo, hi = percentile_interval(boot[v][m], level)
            row = {"value": est[v][m], "lo": lo, "hi": hi, "diff": nan, "diff_lo": nan, "diff_hi": nan, "p": nan}
            if reference in scores and v != reference and math.isfinite(diff := est[v][m] - est[reference][m]):
                d = boot[v][m] - boot[reference][m]
                d = d[np.isfinite(d)]
                row["diff"] = diff
                row["diff_lo"], row["diff_hi"] = percentile_interval(d, level)
                if d.size:
                    row["p"] = float(min(1.0, 2 * min(np.mean(d <= 0), np.mean(d >= 0))))
            out[v][m] = row
    return out


#: the comparison entries beside each value in the flat metrics, for every variant but the reference
COMPARISON = ("diff", "diff_lo", "diff_hi", "p")


def flat_metrics(
    prefix: str, results: dict[str, dict[str, dict[str, float]]], suffix: str, reference: str
) -> dict[str, float]:
    """`compare`'s results as metrics.json keys: `{prefix}.{variant}.{metric}{suffix}` (the value) and, for every
    variant but the reference, `...{suffix}.diff`, `.diff_lo`, `.diff_hi`, `.p`."""
    out: dict[str, float] = {}
    for v, m in results.items():
        for k in METRICS:
            out[f"{prefix}.{v}.{k}{suffix}"] = m[k]["value"]
            if v != reference:
                out.update({f"{prefix}.{v}.{k}{suffix}.{c}": m[k][c] for c in COMPARISON})
    return out
