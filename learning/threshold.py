"""The decision threshold on predicted contact probability that maximises F1 on training frames.

Why: with focal alpha 0.9 on soft labels the loss-optimal probability crosses 0.5 where the soft label
is only ~0.1 (a ~10 mm gap, while contact is <= 5 mm), so F1 at the paper's c >= 0.5 is capped near
0.57 even for a perfect minimiser of the loss. The paper's metric stays as it is; a threshold chosen on
the training frames only (never the test splits) is saved with the model and reported beside it
(`f1_cal`, docs/decisions.md).
"""

from __future__ import annotations

import numpy as np

from learning.metrics import THRESHOLD


def best_f1_threshold(prob: np.ndarray, gt: np.ndarray, gt_threshold: float = THRESHOLD) -> float:
    """The threshold t maximising the pooled F1 of (prob >= t) against (gt >= gt_threshold).

    Every distinct predicted value is a candidate cut: predicting the top k points positive gives
    F1 = 2 TP_k / (k + P) (P: positives in the truth). The returned t lies halfway between the chosen
    value and the next lower one, so nearby predictions on unseen frames fall on the same side.
    With no positive in the truth there is nothing to calibrate, and the paper's 0.5 is returned.
    Ties go to the highest threshold (the fewest predicted contacts).
    """
    p = np.asarray(prob, dtype=np.float64).ravel()
    g = np.asarray(gt).ravel() >= gt_threshold
    if p.shape != g.shape:
        raise ValueError(f"prob and gt must have the same number of points, got {p.size} and {g.size}")
    positives = int(g.sum())
    if positives == 0 or p.size == 0:
        return THRESHOLD
    order = np.argsort(-p, kind="stable")
    ps, tp = p[order], np.cumsum(g[order])
    last = np.flatnonzero(np.r_[ps[1:] != ps[:-1], True])  # last index of each run of equal values
    k = last + 1
    f1 = 2.0 * tp[last] / (k + positives)
    best = int(np.argmax(f1))  # first maximum: the highest cut among ties
    hi = ps[last[best]]
    lo = ps[last[best] + 1] if last[best] + 1 < ps.size else 0.0
    return float(np.clip(0.5 * (hi + lo), 1e-6, 1.0 - 1e-6))
