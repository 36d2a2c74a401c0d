"""Contact F1 (pooled and per frame), force MSE and its normalization."""

from __future__ import annotations

import numpy as np

from learning.metrics import f1_from_counts, f1_per_frame, f1_pooled, f1_pooled_counts, force_mse, force_nmse


def test_f1_pooled_and_per_frame() -> None:
    gt = np.array([[1.0, 0.6, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.9, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    pred = np.array([[0.5, 0.2, 0.7, 0.0], [0.1, 0.0, 0.0, 0.0], [0.99, 0.0, 0.0, 0.0], [0.0, 0.8, 0.0, 0.0]])
    # frame 0: TP 1 (0.5 counts), FN 1, FP 1 -> 0.5; frame 1: nothing -> NaN; frame 2: 1.0; frame 3: FP only -> 0
    f = f1_per_frame(pred, gt)
    np.testing.assert_array_equal(np.isnan(f), [False, True, False, False])
    np.testing.assert_allclose(f[[0, 2, 3]], [0.5, 1.0, 0.0])
    assert np.nanmean(f) == 0.5
    # pooled: TP 2, FP 2, FN 1 -> 2 TP / (2 TP + FP + FN) = 4 / 7
    assert abs(f1_pooled(pred, gt) - 4 / 7) < 1e-12
    # the same pool from counts: per-frame rows of (tp, fp, fn) summed
    assert f1_pooled_counts(np.array([[1, 1, 1], [0, 0, 0], [1, 0, 0], [0, 1, 0]])) == f1_pooled(pred, gt)
    assert np.isnan(f1_pooled_counts(np.zeros((2, 3)))) and np.isnan(f1_from_counts(0, 0, 0))


def test_empty_case_is_nan_in_aggregate_and_per_frame_alike() -> None:
    """No contact in truth or prediction: nothing to score, NaN both ways (not 1.0 pooled, NaN per frame)."""
    empty = np.zeros((3, 4))
    assert np.isnan(f1_pooled(empty, empty))
    assert np.isnan(f1_per_frame(empty, empty)).all()
    # one side with contact is a score, not NaN: only false positives (or negatives) score 0
    one = empty.copy()
    one[1, 2] = 0.9
    assert f1_pooled(one, empty) == 0.0 and f1_pooled(empty, one) == 0.0
    np.testing.assert_array_equal(np.isnan(f1_per_frame(one, empty)), [True, False, True])


def test_f1_with_the_truth_thresholded_apart() -> None:
    """A calibrated threshold moves the prediction's cut only; the truth stays at 0.5."""
    gt = np.array([[1.0, 0.6, 0.3, 0.0]])
    pred = np.array([[0.35, 0.32, 0.31, 0.1]])
    assert f1_pooled(pred, gt) == 0.0  # nothing predicted at 0.5: FN 2
    # at 0.3: TP 2, FP 1 (0.31 against a truth of 0.3 < 0.5), FN 0 -> 4 / 5
    assert abs(f1_pooled(pred, gt, 0.3, gt_threshold=0.5) - 4 / 5) < 1e-12
    # the same threshold on both sides would count the truth's 0.3 as contact: TP 3 -> 1.0
    assert f1_pooled(pred, gt, 0.3) == 1.0
    np.testing.assert_allclose(f1_per_frame(pred, gt, 0.3, gt_threshold=0.5), [4 / 5])


def test_force_mse_and_normalized() -> None:
    gt = np.array([[[0.0, 0.0, 2.0], [0.0, 0.0, 0.0]]])
    pred = np.array([[[0.0, 1.0, 2.0], [1.0, 1.0, 0.0]]])
    assert force_mse(pred, gt) == (1.0 + 2.0) / 2  # squared error norms 1 and 2, mean over points
    assert force_nmse(pred, gt) == 1.5 / 2.0  # mean |f_gt|^2 = 4 / 2
    assert force_nmse(np.zeros_like(gt), gt) == 1.0  # predicting zero everywhere
    assert np.isnan(force_nmse(pred, np.zeros_like(gt)))
