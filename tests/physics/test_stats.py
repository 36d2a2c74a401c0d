"""The statistics module: intervals and tests against values known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from physics.stats import fisher_p, holm, mcnemar_exact, percentile_interval, resample, unit_weights, wilson_interval


def test_the_percentile_interval_is_the_quantiles_of_the_finite_values() -> None:
    v = np.r_[np.arange(101.0), np.nan, np.inf]
    assert percentile_interval(v, 0.9) == pytest.approx((5.0, 95.0))
    assert all(math.isnan(x) for x in percentile_interval(np.array([np.nan, np.inf])))


def test_a_bootstrap_of_the_mean_has_the_normal_width() -> None:
    v = np.random.default_rng(0).normal(1.0, 0.5, 200)
    means = v[resample(len(v), 2000, np.random.default_rng(1))].mean(axis=1)
    lo, hi = percentile_interval(means)
    assert lo < v.mean() < hi
    assert hi - lo == pytest.approx(2 * 1.96 * v.std() / np.sqrt(200), rel=0.1)


def test_unit_weights_count_each_rows_unit() -> None:
    unit = np.array([7, 7, 3, 9, 9, 9])
    w = unit_weights(unit, 50, np.random.default_rng(2))
    assert w.shape == (50, 6)
    # rows of one unit share its count, and each draw picks as many units as there are
    assert np.array_equal(w[:, 0], w[:, 1]) and np.array_equal(w[:, 3], w[:, 5])
    assert np.array_equal(w[:, [0, 2, 3]].sum(axis=1), np.full(50, 3.0))
    # the same generator state gives the same draws as `resample` (comparisons stay paired)
    picks = resample(3, 50, np.random.default_rng(2))
    assert np.array_equal(w[:, 2], (picks == 0).sum(axis=1))  # unit 3 is the first of the sorted ids


def test_wilson_matches_its_formula_and_the_exact_tests_their_tables() -> None:
    lo, hi = wilson_interval(8, 10)
    z = 1.959963984540054
    centre, half = (0.8 + z * z / 20) / (1 + z * z / 10), z / (1 + z * z / 10) * math.sqrt(0.016 + z * z / 400)
    assert (lo, hi) == pytest.approx((centre - half, centre + half))
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0) and all(math.isnan(x) for x in wilson_interval(0, 0))
    assert fisher_p(10, 10, 0, 10) == pytest.approx(2 / math.comb(20, 10))
    assert fisher_p(5, 10, 5, 10) == pytest.approx(1.0)
    a = np.array([True] * 5 + [False] * 3)
    assert mcnemar_exact(a, ~a & False) == pytest.approx(2 * 0.5**5)  # five discordant pairs, all one way
    assert mcnemar_exact(a, a) == 1.0


def test_holm_steps_down() -> None:
    assert holm({"a": 0.01, "b": 0.04, "c": 0.03}, 0.05) == {"a": True, "b": False, "c": False}
    assert holm({"a": 0.01, "b": 0.02}, 0.05) == {"a": True, "b": True}  # 0.01 <= .025, 0.02 <= .05
    assert holm({"a": 0.2}, 0.05) == {"a": False}
