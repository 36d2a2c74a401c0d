"""Scores of predicted contact fields, with episode-bootstrap intervals and paired tests (seed appendix).

Frames of one episode are correlated, so the unit of resampling is the episode: each bootstrap draw
takes episodes with replacement and recomputes every metric from per-frame sums. The paired test of a
variant against the reference uses the same draws for both, so their difference is resampled jointly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

METRICS = ("f1", "f1_frame", "force_mse", "force_nmse")


@dataclass(frozen=True)
class FrameScores:
    """Per-frame sums: contact counts at c >= threshold and squared force errors (N^2)."""

    tp: np.ndarray
    fp: np.ndarray
    fn: np.ndarray
    sq_err: np.ndarray  # sum over points of |f_pred - f_gt|^2
    gt_sq: np.ndarray  # sum over points of |f_gt|^2
    points: np.ndarray  # points per frame


def frame_scores(prob_pred: np.ndarray, prob_gt: np.ndarray, force_pred: np.ndarray, force_gt: np.ndarray,
                 threshold: float = 0.5) -> FrameScores:
    pred, gt = prob_pred >= threshold, prob_gt >= threshold
    return FrameScores(
        tp=(pred & gt).sum(1).astype(float),
        fp=(pred & ~gt).sum(1).astype(float),
        fn=(~pred & gt).sum(1).astype(float),
        sq_err=((force_pred - force_gt) ** 2).sum((1, 2)),
        gt_sq=(force_gt**2).sum((1, 2)),
        points=np.full(len(prob_pred), float(prob_pred.shape[1])),
    )


def _metrics(s: FrameScores, w: np.ndarray) -> dict[str, np.ndarray]:
    """Metrics under frame weights w (..., F): 1 for the data itself, episode counts for a bootstrap draw."""
    tp, fp, fn = w @ s.tp, w @ s.fp, w @ s.fn
    denom = 2 * tp + fp + fn
    f1 = np.divide(2 * tp, denom, out=np.full_like(denom, np.nan), where=denom > 0)
    fd = 2 * s.tp + s.fp + s.fn
    has = fd > 0  # frames with contact in the prediction or the truth
    f1_frames = np.divide(2 * s.tp, fd, out=np.zeros_like(fd), where=has)
    wn = w @ has.astype(float)
    f1_frame = np.divide(w @ f1_frames, wn, out=np.full_like(wn, np.nan), where=wn > 0)
    n = w @ s.points
    mse = (w @ s.sq_err) / n
    gt = (w @ s.gt_sq) / n
    nmse = np.divide(mse, gt, out=np.full_like(mse, np.nan), where=gt > 0)
    return {"f1": f1, "f1_frame": f1_frame, "force_mse": mse, "force_nmse": nmse}


def point_estimates(s: FrameScores) -> dict[str, float]:
    return {k: float(v) for k, v in _metrics(s, np.ones(len(s.tp))).items()}


def episode_weights(episode: np.ndarray, draws: int, rng: np.random.Generator) -> np.ndarray:
    """(draws, F) frame weights: how often each frame's episode was drawn in each bootstrap sample."""
    ids, inv = np.unique(episode, return_inverse=True)
    picks = rng.integers(0, len(ids), size=(draws, len(ids)))
    counts = np.stack([np.bincount(p, minlength=len(ids)) for p in picks]).astype(float)
    return counts[:, inv]


def compare(scores: dict[str, FrameScores], episode: np.ndarray, reference: str, draws: int, rng: np.random.Generator,
            level: float = 0.95) -> dict[str, dict[str, dict[str, float]]]:
    """{variant: {metric: {value, lo, hi, p}}}: percentile interval, and the paired two-sided bootstrap
    p-value of the difference to `reference` (NaN for the reference itself)."""
    w = episode_weights(episode, draws, rng)
    boot = {v: _metrics(s, w) for v, s in scores.items()}
    a = (1 - level) / 2
    out: dict[str, dict[str, dict[str, float]]] = {}
    for v, s in scores.items():
        est = point_estimates(s)
        out[v] = {}
        for m in METRICS:
            b = boot[v][m][np.isfinite(boot[v][m])]
            lo, hi = (np.quantile(b, [a, 1 - a]) if b.size else (np.nan, np.nan))
            p = np.nan
            if reference in scores and v != reference:
                d = boot[v][m] - boot[reference][m]
                d = d[np.isfinite(d)]
                if d.size:
                    p = float(min(1.0, 2 * min(np.mean(d <= 0), np.mean(d >= 0))))
            out[v][m] = {"value": est[m], "lo": float(lo), "hi": float(hi), "p": p}
    return out
