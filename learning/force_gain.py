"""The force head's output gain, fitted on calibration frames (the force analogue of the decision
threshold, docs/decisions.md #33).

A short run's force head can ring above the truth on tools it did not fit: its errors then exceed the
all-zero prediction's (nMSE > 1). The least-squares gain s = Σ f_pred·f_gt / Σ |f_pred|² on frames held
out of fitting shrinks a head whose predictions are in the right place but too large, and can only lower
those frames' squared error: at s, Σ|s f_pred - f_gt|² = Σ|f_gt|² - (Σ f_pred·f_gt)² / Σ|f_pred|² ≤
Σ|f_gt|². The train stage takes the median of the gains of its held-out tools (or episodes), never above 1
(`median_gain`, docs/decisions.md #35). The gain is folded into the head's last Linear layer, so the
saved weights are the evaluated model.
"""

from __future__ import annotations

import numpy as np
import torch

from learning.pointnet2 import ContactFieldNet


def least_squares_gain(pred: np.ndarray, gt: np.ndarray) -> float:
    """argmin over s >= 0 of Σ |s pred - gt|² (1 when the prediction is all zero: nothing to scale)."""
    p = np.asarray(pred, dtype=np.float64)
    g = np.asarray(gt, dtype=np.float64)
    if p.shape != g.shape:
        raise ValueError(f"pred and gt must have the same shape, got {p.shape} and {g.shape}")
    energy = float(np.sum(p * p))
    return 1.0 if energy == 0.0 else max(0.0, float(np.sum(p * g)) / energy)


def median_gain(pred: np.ndarray, gt: np.ndarray, groups: np.ndarray) -> float:
    """The median over groups (tools, episodes) of each group's least-squares gain, in log scale (an even
    count takes the geometric mean of the middle two; one group: its least-squares gain), capped at 1.

    Capped: a gain only shrinks the head. A split's nMSE is convex in the gain and 1 at gain 0, so any gain
    in [0, 1] scores at most the worse of the raw head and no force, on every split; an amplification
    fitted on a few tools has no such bound (seed 2 of the demo: gain 1.57, test nMSE 0.55 -> 0.97).

    Why not one pooled fit: the pooled gain is set by the group whose predictions are largest. The demo's
    sim calibration split holds one tool per category, and on one of its scrapers every model predicts
    forces 100-400x the truth (per-tool gains 0.008 to 90 on the same model), so the pooled gain swung
    from 0.16 to 1.75 over seeds and pushed test nMSE above 1 both ways (docs/decisions.md #35)."""
    groups = np.asarray(groups)
    if len(groups) != len(pred):
        raise ValueError(f"groups must give one group per frame: {len(groups)} for {len(pred)} frames")
    gains = np.array([least_squares_gain(pred[groups == g], gt[groups == g]) for g in np.unique(groups)])
    return min(1.0, float(np.exp(np.median(np.log(np.maximum(gains, 1e-12))))))


@torch.no_grad()
def scale_force_head(model: ContactFieldNet, gain: float) -> None:
    """Multiply every force the model predicts by `gain` (the head's last layer is linear)."""
    if not np.isfinite(gain) or gain < 0.0:
        raise ValueError(f"force gain must be a finite number >= 0, got {gain}")
    model.force_head.out.weight.mul_(gain)
    model.force_head.out.bias.mul_(gain)
