"""The loop's comparison of steps: pooled F1, paired episode-bootstrap intervals, recovery of a gap."""

from __future__ import annotations

import numpy as np
import pytest

from learning.loop import compare_steps
from learning.metrics import f1_pooled_counts


def _counts(rng: np.random.Generator, episodes: np.ndarray, precision: float) -> np.ndarray:
    """Per frame (tp, fp, fn) of a detector with the given precision and recall."""
    tp = rng.integers(5, 15, len(episodes)).astype(float)
    return np.stack([tp, tp * (1 / precision - 1), tp * (1 / precision - 1)], axis=1)


def test_f1_pooled_counts_is_the_f1_of_summed_counts() -> None:
    assert f1_pooled_counts(np.array([[2, 1, 1], [2, 0, 2]])) == pytest.approx(2 * 4 / (2 * 4 + 1 + 3))
    assert np.isnan(f1_pooled_counts(np.zeros((3, 3))))


def test_recovery_is_zero_at_the_baseline_one_at_the_target_and_half_between() -> None:
    rng = np.random.default_rng(0)
    episodes = np.repeat(np.arange(12), 8)
    base = _counts(rng, episodes, 0.2)
    target = base * [1.0, 0.25, 0.25]  # fewer errors: a higher F1 on the same frames
    tp, fp, fn = base.sum(0)
    f_base, f_target = f1_pooled_counts(base), f1_pooled_counts(target)
    # the counts at which the pooled F1 is halfway: scale the errors to hit the midpoint exactly
    want = (f_base + f_target) / 2
    err = 2 * tp * (1 / want - 1) / (fp + fn)
    half = base * [1.0, err, err]
    res = compare_steps({"b": base, "t": target, "h": half}, episodes, baseline="b", target="t", draws=400)
    assert res["b"]["recovery"] == 0 and res["t"]["recovery"] == pytest.approx(1.0)
    assert res["h"]["recovery"] == pytest.approx(0.5, abs=1e-9)
    lo, hi = res["h"]["recovery_ci"]
    assert lo <= 0.5 <= hi and hi - lo < 0.2  # paired draws: the interval is narrow where the sets move together
    lo, hi = res["t"]["f1_ci"]
    assert lo <= f_target <= hi


def test_seed_repeats_score_their_mean_and_widen_the_interval_by_the_runs_spread() -> None:
    rng = np.random.default_rng(1)
    episodes = np.repeat(np.arange(12), 8)
    base = _counts(rng, episodes, 0.2)
    good, bad = base * [1.0, 0.25, 0.25], base * [1.0, 0.6, 0.6]
    one = compare_steps({"b": base, "r": good}, episodes, baseline="b", target="r", draws=400)
    res = compare_steps(
        {"b": base, "r": [good, bad], "s": [good]},
        episodes,
        baseline="b",
        target="r",
        draws=400,
        changes_from={"s": "r"},
    )
    assert res["r"]["runs"] == 2 and res["r"]["f1"] == pytest.approx(
        (f1_pooled_counts(good) + f1_pooled_counts(bad)) / 2
    )
    assert res["s"]["f1"] == pytest.approx(f1_pooled_counts(good)) and res["s"]["runs"] == 1
    assert res["s"]["change"] == pytest.approx(f1_pooled_counts(good) - res["r"]["f1"])
    lo, hi = res["r"]["f1_ci"]
    assert lo < f1_pooled_counts(bad) + 0.01 and hi > f1_pooled_counts(good) - 0.01  # both runs' F1s lie inside
    width = np.diff(res["r"]["f1_ci"])[0]
    assert width > 1.5 * np.diff(one["r"]["f1_ci"])[0]  # the runs' spread is in the interval
    assert (
        one["r"]["f1_ci"]
        == compare_steps({"b": base, "r": [good]}, episodes, baseline="b", target="r", draws=400)["r"]["f1_ci"]
    )  # one run: the episodes' interval alone
