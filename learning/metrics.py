"""Evaluation metrics in numpy (DESIGN 7): contact F1 and force MSE, plus a bootstrap interval.

Conventions:
- Contact is binary at c >= 0.5 on both sides (the soft labels are thresholded like the predictions).
- Aggregate F1 pools all points of all frames: 2 TP / (2 TP + FP + FN).
- Per-frame F1 is NaN on frames with no contact in either prediction or label (nothing to score);
  the mean per frame ignores those frames. A frame with only false positives scores 0.
- Force MSE is the mean over points of the squared error vector norm |f_pred - f_gt|^2 (N^2), i.e.
  summed over x, y, z, not averaged; the normalized MSE divides it by the mean |f_gt|^2 over the same
  points (1.0 = as bad as predicting zero force everywhere; NaN when all labels are zero).
"""

from __future__ import annotations

import numpy as np

THRESHOLD = 0.5


def _confusion(pred: np.ndarray, gt: np.ndarray, threshold: float, axis: int | None) -> tuple[np.ndarray, ...]:
    p, g = np.asarray(pred) >= threshold, np.asarray(gt) >= threshold
    tp = np.sum(p & g, axis=axis)
    fp = np.sum(p & ~g, axis=axis)
    fn = np.sum(~p & g, axis=axis)
    return tp, fp, fn


def f1_aggregate(pred: np.ndarray, gt: np.ndarray, threshold: float = THRESHOLD) -> float:
    """F1 over all points pooled; 1.0 when neither side has any contact."""
    tp, fp, fn = _confusion(pred, gt, threshold, None)
    den = 2 * tp + fp + fn
    return 1.0 if den == 0 else float(2 * tp / den)


def f1_per_frame(pred: np.ndarray, gt: np.ndarray, threshold: float = THRESHOLD) -> np.ndarray:
    """F1 of each frame for (F, T) arrays -> (F,), NaN where a frame has no contact on either side."""
    p, g = np.asarray(pred).reshape(len(pred), -1), np.asarray(gt).reshape(len(gt), -1)
    tp, fp, fn = _confusion(p, g, threshold, 1)
    den = 2 * tp + fp + fn
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, 2 * tp / np.maximum(den, 1), np.nan)


def f1_mean_frame(pred: np.ndarray, gt: np.ndarray, threshold: float = THRESHOLD) -> float:
    """Mean per-frame F1 over the frames that have contact on some side (NaN if none has)."""
    f = f1_per_frame(pred, gt, threshold)
    return float(np.nanmean(f)) if np.any(~np.isnan(f)) else float("nan")


def force_mse(f_pred: np.ndarray, f_gt: np.ndarray) -> float:
    """Mean over points of |f_pred - f_gt|^2 (N^2), arrays (..., 3)."""
    d = np.asarray(f_pred, dtype=np.float64) - np.asarray(f_gt, dtype=np.float64)
    return float(np.mean(np.sum(d * d, axis=-1)))


def force_nmse(f_pred: np.ndarray, f_gt: np.ndarray) -> float:
    """force_mse / mean |f_gt|^2 (dimensionless); NaN when every label is zero."""
    g = np.asarray(f_gt, dtype=np.float64)
    ref = float(np.mean(np.sum(g * g, axis=-1)))
    return force_mse(f_pred, f_gt) / ref if ref > 0 else float("nan")


def bootstrap_ci(
    values: np.ndarray, rng: np.random.Generator, n_boot: int = 1000, level: float = 0.95
) -> tuple[float, float, float]:
    """Mean of per-unit values (frames or episodes; NaNs dropped) and its percentile bootstrap interval.

    Resample the units that are independent (episodes, not markers or points) for honest intervals.
    """
    v = np.asarray(values, dtype=np.float64)
    v = v[~np.isnan(v)]
    if len(v) == 0:
        return float("nan"), float("nan"), float("nan")
    means = v[rng.integers(0, len(v), size=(n_boot, len(v)))].mean(axis=1)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return float(v.mean()), float(lo), float(hi)
