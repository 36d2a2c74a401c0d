"""The max-F1 decision threshold: known optima, ties, and the cases with nothing to calibrate."""

from __future__ import annotations

import numpy as np
import pytest

from learning.metrics import f1_pooled
from learning.threshold import best_f1_threshold


def test_threshold_separates_a_perfectly_ranked_prediction() -> None:
    prob = np.array([0.9, 0.8, 0.7, 0.3, 0.2, 0.1])
    gt = np.array([1.0, 0.9, 0.6, 0.4, 0.0, 0.0])  # soft labels: contact where >= 0.5
    t = best_f1_threshold(prob, gt)
    assert t == pytest.approx(0.5)  # halfway between 0.7 (last contact) and 0.3 (first non-contact)
    assert f1_pooled(prob >= t, gt) == 1.0


def test_threshold_above_one_half_when_the_model_is_shifted_up() -> None:
    """A model that ranks well but overshoots (soft-label focal loss) gets a threshold above 0.5."""
    rng = np.random.default_rng(0)
    gt = (rng.random((20, 64)) < 0.1).astype(float)
    prob = np.clip(0.55 + 0.4 * gt + rng.normal(0, 0.02, gt.shape), 0, 1)
    t = best_f1_threshold(prob, gt)
    assert 0.6 < t < 0.9
    assert f1_pooled(prob >= t, gt) == 1.0 > f1_pooled(prob, gt)  # F1 at 0.5 calls everything a contact


def test_the_best_cut_is_the_true_maximum_of_f1() -> None:
    rng = np.random.default_rng(1)
    gt = (rng.random(500) < 0.2).astype(float)
    prob = np.clip(0.3 * gt + rng.random(500) * 0.7, 0, 1)
    t = best_f1_threshold(prob, gt)
    brute = max(f1_pooled(prob >= c, gt) for c in np.unique(prob))
    assert f1_pooled(prob >= t, gt) == pytest.approx(brute)


def test_nothing_to_calibrate_gives_the_papers_threshold_and_shapes_must_agree() -> None:
    assert best_f1_threshold(np.array([0.2, 0.9]), np.zeros(2)) == 0.5
    with pytest.raises(ValueError, match="same number of points"):
        best_f1_threshold(np.zeros(3), np.zeros(4))
