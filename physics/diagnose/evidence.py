"""Episode-level statistics of held-out errors: the paired test, the gain and its bootstrap interval (the
intervals, the resampling and Holm's correction are physics/stats.py's).

The unit is the episode: per-episode held-out MSEs of two models are paired, and the test is on
their log ratio (scale-free, so a large episode does not outvote the others), one-sided.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import ttest_1samp

from physics.stats import percentile_interval, resample


def log_ratios(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    tiny = 1e-300
    return np.log(np.maximum(before, tiny)) - np.log(np.maximum(after, tiny))


def paired_p(before: np.ndarray, after: np.ndarray) -> float:
    """One-sided p that `after` has lower held-out error than `before` (t-test on per-episode log ratios)."""
    r = log_ratios(before, after)
    if len(r) < 2:
        return 1.0
    if np.ptp(r) == 0.0:  # no spread: the t statistic is undefined, the sign decides
        return 0.0 if r[0] > 0 else 1.0
    return float(ttest_1samp(r, 0.0, alternative="greater").pvalue)


def relative_gain(before: np.ndarray, after: np.ndarray) -> float:
    """1 - sum(after) / sum(before): the fraction of the held-out MSE removed."""
    total = float(before.sum())
    return 1.0 - float(after.sum()) / total if total > 0 else 0.0


def bootstrap_gain(
    before: np.ndarray, after: np.ndarray, draws: int, rng: np.random.Generator, level: float = 0.95
) -> tuple[float, float]:
    """Percentile interval of `relative_gain` over episodes drawn with replacement."""
    idx = resample(len(before), draws, rng)
    b, a = before[idx].sum(axis=1), after[idx].sum(axis=1)
    return percentile_interval(1.0 - a / np.where(b > 0, b, 1.0), level)


def selection_stability(
    before: np.ndarray, afters: dict[str, np.ndarray], chosen: str, draws: int, rng: np.random.Generator
) -> float:
    """Fraction of episode resamples in which `chosen` still has the largest held-out gain."""
    names = sorted(afters)
    idx = resample(len(before), draws, rng)
    b = before[idx].sum(axis=1)
    gains = np.stack([1.0 - afters[k][idx].sum(axis=1) / b for k in names])
    return float(np.mean(np.argmax(gains, axis=0) == names.index(chosen)))
