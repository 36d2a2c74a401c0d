"""Metrics on hand-made cases, and the episode bootstrap's coverage at about the nominal rate."""

from __future__ import annotations

import numpy as np
import pytest

from learning.evaluation import compare, frame_scores, point_estimates


def test_known_f1_and_mse() -> None:
    # frame 0: 2 tp, 1 fp, 1 fn -> F1 = 4/6; frame 1: no contact anywhere (left out of the per-frame mean)
    pred = np.array([[0.9, 0.8, 0.7, 0.1, 0.2], [0.0, 0.0, 0.0, 0.0, 0.0]])
    gt = np.array([[1.0, 1.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0]])
    f_pred = np.zeros((2, 5, 3))
    f_gt = np.zeros((2, 5, 3))
    f_gt[0, 0] = [0.0, 0.0, 2.0]  # |err|^2 = 4 on one of 10 points
    est = point_estimates(frame_scores(pred, gt, f_pred, f_gt))
    assert est["f1"] == pytest.approx(4 / 6)
    assert est["f1_frame"] == pytest.approx(4 / 6)
    assert est["force_mse"] == pytest.approx(0.4)
    assert est["force_nmse"] == pytest.approx(1.0)


def test_bootstrap_interval_covers_the_truth_at_about_the_nominal_rate() -> None:
    """Episodes with their own offset (frames correlated within an episode): the 90 % interval of the MSE
    covers the population value in about 90 % of repeated experiments."""
    rng = np.random.default_rng(0)
    true_mse, covered, trials = 1.0, 0, 120
    for _ in range(trials):
        n_ep, per = 30, 8
        ep_scale = rng.gamma(4.0, 0.25, n_ep)  # mean 1: population MSE per point = 1
        err = np.sqrt(np.repeat(ep_scale, per))[:, None, None] * np.c_[rng.normal(size=(n_ep * per, 1)),
                                                                      np.zeros((n_ep * per, 2))][:, None, :]
        s = frame_scores(np.zeros((n_ep * per, 1)), np.zeros((n_ep * per, 1)), err, np.zeros_like(err))
        res = compare({"a": s}, np.repeat(np.arange(n_ep), per), "a", 400, rng, level=0.9)
        covered += res["a"]["force_mse"]["lo"] <= true_mse <= res["a"]["force_mse"]["hi"]
    assert 0.80 <= covered / trials <= 0.97


def test_paired_test_separates_a_real_difference_from_none() -> None:
    rng = np.random.default_rng(1)
    n = 200
    gt = (rng.uniform(size=(n, 20)) > 0.7).astype(float)
    good = np.where(rng.uniform(size=gt.shape) < 0.95, gt, 1 - gt)
    bad = np.where(rng.uniform(size=gt.shape) < 0.75, gt, 1 - gt)
    f = np.zeros((n, 20, 3))
    scores = {"ref": frame_scores(good, gt, f, f), "same": frame_scores(good, gt, f, f), "worse": frame_scores(bad, gt, f, f)}
    res = compare(scores, np.arange(n) // 4, "ref", 500, rng)
    assert res["worse"]["f1"]["p"] < 0.01
    assert res["same"]["f1"]["p"] == 1.0
    assert np.isnan(res["ref"]["f1"]["p"])
