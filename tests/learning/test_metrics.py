"""Contact F1 (aggregate and per frame), force MSE and its normalization, bootstrap interval."""

from __future__ import annotations

import numpy as np

from learning.metrics import bootstrap_ci, f1_aggregate, f1_mean_frame, f1_per_frame, force_mse, force_nmse


def test_f1_aggregate_and_per_frame() -> None:
    gt = np.array([[1.0, 0.6, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.9, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    pred = np.array([[0.5, 0.2, 0.7, 0.0], [0.1, 0.0, 0.0, 0.0], [0.99, 0.0, 0.0, 0.0], [0.0, 0.8, 0.0, 0.0]])
    # frame 0: TP 1 (0.5 counts), FN 1, FP 1 -> 0.5; frame 1: nothing -> NaN; frame 2: 1.0; frame 3: FP only -> 0
    f = f1_per_frame(pred, gt)
    np.testing.assert_array_equal(np.isnan(f), [False, True, False, False])
    np.testing.assert_allclose(f[[0, 2, 3]], [0.5, 1.0, 0.0])
    assert f1_mean_frame(pred, gt) == 0.5
    # pooled: TP 2, FP 2, FN 1 -> 2 TP / (2 TP + FP + FN) = 4 / 7
    assert abs(f1_aggregate(pred, gt) - 4 / 7) < 1e-12
    assert f1_aggregate(np.zeros(5), np.zeros(5)) == 1.0
    assert np.isnan(f1_mean_frame(np.zeros((2, 3)), np.zeros((2, 3))))


def test_force_mse_and_normalized() -> None:
    gt = np.array([[[0.0, 0.0, 2.0], [0.0, 0.0, 0.0]]])
    pred = np.array([[[0.0, 1.0, 2.0], [1.0, 1.0, 0.0]]])
    assert force_mse(pred, gt) == (1.0 + 2.0) / 2  # squared error norms 1 and 2, mean over points
    assert force_nmse(pred, gt) == 1.5 / 2.0  # mean |f_gt|^2 = 4 / 2
    assert force_nmse(np.zeros_like(gt), gt) == 1.0  # predicting zero everywhere
    assert np.isnan(force_nmse(pred, np.zeros_like(gt)))


def test_bootstrap_interval_brackets_the_mean() -> None:
    v = np.random.default_rng(0).normal(1.0, 0.5, 200)
    mean, lo, hi = bootstrap_ci(np.r_[v, np.nan], np.random.default_rng(1), n_boot=500)
    assert lo < mean < hi and abs(mean - v.mean()) < 1e-12
    assert abs((hi - lo) - 2 * 1.96 * v.std() / np.sqrt(200)) < 0.03
