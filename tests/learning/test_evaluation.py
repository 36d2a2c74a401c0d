"""Metrics on hand-made cases, the episode bootstrap's coverage at about the nominal rate, the paired
comparison's difference and interval, the empty case, models without a probability head, and f1_cal."""

from __future__ import annotations

import numpy as np
import pytest

from learning.evaluation import F1_METRICS, METRICS, compare, frame_scores, point_estimates
from learning.metrics import f1_from_counts, f1_per_frame, f1_pooled, force_mse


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
        err = (
            np.sqrt(np.repeat(ep_scale, per))[:, None, None]
            * np.c_[rng.normal(size=(n_ep * per, 1)), np.zeros((n_ep * per, 2))][:, None, :]
        )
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
    scores = {
        "ref": frame_scores(good, gt, f, f),
        "same": frame_scores(good, gt, f, f),
        "worse": frame_scores(bad, gt, f, f),
    }
    res = compare(scores, np.arange(n) // 4, "ref", 500, rng)
    assert res["worse"]["f1"]["p"] < 0.01
    assert res["same"]["f1"]["p"] == 1.0
    assert np.isnan(res["ref"]["f1"]["p"])


# --------------------------------------------------------------------------------------------- conventions


def _random_case(rng: np.random.Generator, frames: int = 40, points: int = 12):
    """(prob_pred, prob_gt, force_pred, force_gt) of a noisy model, with a few frames empty on both sides."""
    gt = np.where(rng.uniform(size=(frames, points)) < 0.3, rng.uniform(0.5, 1.0, (frames, points)), 0.0)
    pred = np.clip(gt + rng.normal(0.0, 0.3, gt.shape), 0.0, 1.0)
    pred[:5], gt[:5] = 0.0, 0.0  # a few empty frames: left out per frame
    force = rng.normal(size=(frames, points, 3))
    return pred, gt, force, force + rng.normal(0.0, 0.1, force.shape)


def test_empty_case_is_nan_in_aggregate_and_per_frame_like_learning_metrics() -> None:
    empty = np.zeros((3, 4))
    f = np.zeros((3, 4, 3))
    s = frame_scores(empty, empty, f, f, cal_threshold=0.2)
    est = point_estimates(s)
    assert np.isnan(est["f1"]) and np.isnan(est["f1_cal"]) and np.isnan(est["f1_frame"])
    assert np.isnan(f1_from_counts(s.tp, s.fp, s.fn)).all()
    assert np.isnan(f1_pooled(empty, empty))
    # every bootstrap draw of an empty data set is empty too: no interval, no p
    res = compare({"aligned": s, "other": s}, np.arange(3), "aligned", 50, np.random.default_rng(0))
    for key in ("value", "lo", "hi", "diff", "diff_lo", "diff_hi", "p"):
        assert np.isnan(res["other"]["f1"][key])


def test_point_estimates_agree_with_learning_metrics() -> None:
    pred, gt, force, gt_force = _random_case(np.random.default_rng(4))
    est = point_estimates(frame_scores(pred, gt, force, gt_force, cal_threshold=0.35))
    assert est["f1"] == pytest.approx(f1_pooled(pred, gt))
    assert est["f1_frame"] == pytest.approx(np.nanmean(f1_per_frame(pred, gt)))
    assert est["f1_cal"] == pytest.approx(f1_pooled(pred, gt, 0.35, gt_threshold=0.5))
    assert est["f1_cal"] != pytest.approx(est["f1"])  # the threshold was applied
    assert est["force_mse"] == pytest.approx(force_mse(force, gt_force))


# --------------------------------------------------------------------------------------------- no probability head


def test_without_a_probability_head_every_f1_is_nan_and_forces_still_score() -> None:
    rng = np.random.default_rng(5)
    pred, gt, force, gt_force = _random_case(rng)
    scores = {
        "aligned": frame_scores(pred, gt, force, gt_force),
        "no-prob": frame_scores(None, gt, 1.5 * force, gt_force, cal_threshold=0.3),
    }
    assert np.isnan(f1_from_counts(scores["no-prob"].tp, scores["no-prob"].fp, scores["no-prob"].fn)).all()
    res = compare(scores, np.arange(len(pred)) // 4, "aligned", 200, rng)
    for m in F1_METRICS:
        assert all(np.isnan(v) for v in res["no-prob"][m].values()), m
        assert np.isfinite(res["aligned"][m]["value"])
    for m in ("force_mse", "force_nmse"):
        r = res["no-prob"][m]
        assert np.isfinite(r["value"]) and r["diff"] > 0 and r["diff_lo"] > 0 and r["p"] < 0.05


# --------------------------------------------------------------------------------------------- paired comparison


def test_identical_models_differ_by_zero_with_p_one() -> None:
    rng = np.random.default_rng(6)
    pred, gt, force, gt_force = _random_case(rng)
    s = frame_scores(pred, gt, force, gt_force, cal_threshold=0.4)
    twin = frame_scores(pred.copy(), gt.copy(), force.copy(), gt_force.copy(), cal_threshold=0.4)
    res = compare({"aligned": s, "twin": twin}, np.arange(len(pred)) // 4, "aligned", 300, rng)
    for m in METRICS:
        r = res["twin"][m]
        assert (r["diff"], r["diff_lo"], r["diff_hi"], r["p"]) == (0.0, 0.0, 0.0, 1.0), m
        assert r["value"] == res["aligned"][m]["value"] and (r["lo"], r["hi"]) == (
            res["aligned"][m]["lo"],
            res["aligned"][m]["hi"],
        )
        ref = res["aligned"][m]
        assert all(np.isnan(ref[k]) for k in ("diff", "diff_lo", "diff_hi", "p"))  # the reference is not compared


def test_a_clearly_better_model_has_the_right_sign_and_a_small_p() -> None:
    rng = np.random.default_rng(7)
    n, t = 160, 20
    gt = (rng.uniform(size=(n, t)) > 0.7).astype(float)
    good = np.where(rng.uniform(size=gt.shape) < 0.95, gt, 1 - gt)
    bad = np.where(rng.uniform(size=gt.shape) < 0.7, gt, 1 - gt)
    f_gt = rng.normal(size=(n, t, 3))
    scores = {
        "aligned": frame_scores(good, gt, f_gt + rng.normal(0, 0.1, f_gt.shape), f_gt, cal_threshold=0.5),
        "worse": frame_scores(bad, gt, f_gt + rng.normal(0, 0.5, f_gt.shape), f_gt, cal_threshold=0.5),
    }
    res = compare(scores, np.arange(n) // 4, "aligned", 500, rng)
    est = {v: point_estimates(s) for v, s in scores.items()}
    for m, sign in (("f1", -1), ("f1_cal", -1), ("f1_frame", -1), ("force_mse", 1), ("force_nmse", 1)):
        r = res["worse"][m]
        assert r["diff"] == pytest.approx(est["worse"][m] - est["aligned"][m])  # variant - reference
        assert sign * r["diff"] > 0 and sign * r["diff_lo"] > 0 and sign * r["diff_hi"] > 0, m
        assert r["diff_lo"] <= r["diff"] <= r["diff_hi"]
        assert r["p"] < 0.01, m


# --------------------------------------------------------------------------------------------- calibrated threshold


def test_f1_cal_scores_the_prediction_at_the_model_threshold_and_is_bootstrapped() -> None:
    """A model whose probabilities are all scaled below 0.5 scores 0 at 0.5 and fully at its own threshold;
    the paired test sees that difference in f1_cal, not in f1."""
    rng = np.random.default_rng(8)
    n, t = 80, 10
    gt = (rng.uniform(size=(n, t)) > 0.6).astype(float)
    f = np.zeros((n, t, 3))
    timid = 0.4 * gt  # contact predicted at 0.4, the rest at 0
    scores = {"aligned": frame_scores(timid, gt, f, f), "calibrated": frame_scores(timid, gt, f, f, cal_threshold=0.3)}
    res = compare(scores, np.arange(n) // 4, "aligned", 300, rng)
    assert res["aligned"]["f1"]["value"] == 0.0 and res["aligned"]["f1_cal"]["value"] == 0.0  # default: at 0.5
    assert res["calibrated"]["f1"]["value"] == 0.0 and res["calibrated"]["f1_cal"]["value"] == 1.0
    assert res["calibrated"]["f1_cal"]["diff"] == 1.0 and res["calibrated"]["f1_cal"]["diff_lo"] == 1.0
    assert res["calibrated"]["f1_cal"]["p"] < 0.01 and res["calibrated"]["f1"]["p"] == 1.0
    # the truth stays at 0.5: soft labels at 0.35 are no contact even for a threshold of 0.3
    soft = frame_scores(np.full((1, 2), 0.4), np.array([[0.35, 0.9]]), f[:1, :2], f[:1, :2], cal_threshold=0.3)
    assert (soft.tp_cal[0], soft.fp_cal[0], soft.fn_cal[0]) == (1.0, 1.0, 0.0)


def test_a_single_episode_gives_no_interval_and_no_p() -> None:
    """Every draw of one episode is the data itself: a zero-width interval and p = 0 would claim certainty."""
    rng = np.random.default_rng(9)
    pred, gt, force, gt_force = _random_case(rng, frames=12)
    scores = {
        "aligned": frame_scores(pred, gt, force, gt_force),
        "other": frame_scores(1 - pred, gt, 2 * force, gt_force),
    }
    res = compare(scores, np.zeros(12, dtype=int), "aligned", 100, rng)
    for m in METRICS:
        r = res["other"][m]
        assert np.isfinite(r["value"]) and np.isfinite(r["diff"]), m
        assert all(np.isnan(r[k]) for k in ("lo", "hi", "diff_lo", "diff_hi", "p")), m
