"""The project's statistics in one place: percentile intervals, the unit bootstrap, binomial intervals and the
exact tests, used by evaluation, the orderings, the loop, diagnose and the policy tables.

It lives at the bottom of the domain (learning borrows it from physics, as it borrows physics.rotations) because
diagnose, in physics, uses it too. The resampled unit is whatever is independent — episodes, never frames or
points — and every draw goes through `resample`, so two comparisons made from one generator stay paired.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats as sps

LEVEL = 0.95


def percentile_interval(values: np.ndarray, level: float = LEVEL) -> tuple[float, float]:
    """(lo, hi): the percentile interval of the finite values of a bootstrap distribution; NaN, NaN when none is
    finite (a metric that does not exist on this data)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if not v.size:
        return math.nan, math.nan
    a = (1 - level) / 2
    lo, hi = np.quantile(v, [a, 1 - a])
    return float(lo), float(hi)


def resample(units: int, draws: int, rng: np.random.Generator) -> np.ndarray:
    """(draws, units) indices of the units drawn with replacement: one bootstrap sample per row."""
    return rng.integers(0, units, size=(draws, units))


def unit_weights(unit: np.ndarray, draws: int, rng: np.random.Generator) -> np.ndarray:
    """(draws, F) weights of F rows grouped by `unit` (F,): how often each row's unit was drawn in each bootstrap
    sample, so a weighted sum over rows is the sum over the resampled units."""
    ids, inv = np.unique(unit, return_inverse=True)
    picks = resample(len(ids), draws, rng)
    counts = np.stack([np.bincount(p, minlength=len(ids)) for p in picks]).astype(float)
    return counts[:, inv]


def wilson_interval(successes: int, trials: int, level: float = LEVEL) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (NaN, NaN for no trials)."""
    if trials == 0:
        return math.nan, math.nan
    z = float(sps.norm.ppf(0.5 + level / 2))
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials))
    return max(0.0, centre - half), min(1.0, centre + half)


def fisher_p(a_successes: int, a_trials: int, b_successes: int, b_trials: int) -> float:
    """Two-sided p of Fisher's exact test that two independent binomial proportions are equal."""
    table = [[a_successes, a_trials - a_successes], [b_successes, b_trials - b_successes]]
    return float(sps.fisher_exact(table, alternative="two-sided")[1])


def mcnemar_exact(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided exact McNemar p of paired successes a, b (bool): the binomial test of the discordant pairs."""
    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    if only_a + only_b == 0:
        return 1.0
    return float(sps.binomtest(only_a, only_a + only_b, 0.5).pvalue)


def holm(p: dict[str, float], alpha: float) -> dict[str, bool]:
    """Holm's step-down procedure: which hypotheses are rejected at family level alpha."""
    order = sorted(p, key=lambda k: (p[k], k))
    m = len(order)
    out = dict.fromkeys(p, False)
    for i, k in enumerate(order):
        if p[k] > alpha / (m - i):
            break
        out[k] = True
    return out


def holm_thresholds(p: dict[str, float], alpha: float) -> dict[str, float]:
    """The level Holm's procedure holds each hypothesis to: alpha / (m - rank) at its rank in the p order
    (passing it is necessary, not sufficient: the step-down stops at the first failure)."""
    order = sorted(p, key=lambda k: (p[k], k))
    return {k: alpha / (len(order) - i) for i, k in enumerate(order)}
