"""Episode-level statistics: paired tests of held-out errors, Holm's correction, bootstrap intervals.

The unit is the episode: per-episode held-out MSEs of two models are paired, and the test is on
their log ratio (scale-free, so a large episode does not outvote the others), one-sided.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import ttest_1samp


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


def bootstrap_gain(before: np.ndarray, after: np.ndarray, draws: int, rng: np.random.Generator,
                   level: float = 0.95) -> tuple[float, float]:
    """Percentile interval of `relative_gain` over episodes drawn with replacement."""
    n = len(before)
    idx = rng.integers(0, n, size=(draws, n))
    b, a = before[idx].sum(axis=1), after[idx].sum(axis=1)
    g = 1.0 - a / np.where(b > 0, b, 1.0)
    lo, hi = np.quantile(g, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def selection_stability(before: np.ndarray, afters: dict[str, np.ndarray], chosen: str, draws: int,
                        rng: np.random.Generator) -> float:
    """Fraction of episode resamples in which `chosen` still has the largest held-out gain."""
    names = sorted(afters)
    n = len(before)
    idx = rng.integers(0, n, size=(draws, n))
    b = before[idx].sum(axis=1)
    gains = np.stack([1.0 - afters[k][idx].sum(axis=1) / b for k in names])
    return float(np.mean(np.argmax(gains, axis=0) == names.index(chosen)))


def holm(p: dict[str, float], alpha: float) -> dict[str, bool]:
    """Holm's step-down procedure: which hypotheses are rejected (the effect is real) at family level alpha."""
    order = sorted(p, key=lambda k: (p[k], k))
    m = len(order)
    out = dict.fromkeys(p, False)
    for i, k in enumerate(order):
        if p[k] > alpha / (m - i):
            break
        out[k] = True
    return out
