"""The calibrated threshold folded into the probability head: the folded model's c >= 0.5 is the unfolded
model's c >= t on every point, the forces and the points' order by probability unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from learning.fit import fold_threshold
from learning.pointnet2 import ContactFieldNet
from learning.threshold import best_f1_threshold
from tests.learning.nets import SMALL_NET

CFG = SMALL_NET


def _model() -> ContactFieldNet:
    """A small net whose probabilities spread over (0, 1), so every cut falls among them."""
    torch.manual_seed(0)
    model = ContactFieldNet(CFG).eval()
    with torch.no_grad():
        model.prob_head.out.weight.mul_(50.0)
    return model


@pytest.mark.parametrize("threshold", [0.03, 0.2, 0.7, 0.9])
def test_folded_half_is_the_calibrated_cut(threshold: float) -> None:
    model = _model()
    xyz = torch.rand(3, 64, 3) * 0.03
    feats = torch.randn(3, 64, CFG.in_channels)
    with torch.no_grad():
        p0, f0 = model(xyz, feats)
        fold_threshold(model, threshold)
        p1, f1 = model(xyz, feats)
    t = threshold
    assert torch.equal(f0, f1)
    margin = (p0 - t).abs() > 1e-5  # float rounding at the cut itself
    assert torch.equal((p1 >= 0.5)[margin], (p0 >= t)[margin])
    assert np.array_equal(np.argsort(p0.numpy().ravel(), kind="stable"), np.argsort(p1.numpy().ravel(), kind="stable"))


def test_folding_the_chosen_threshold_makes_half_the_max_f1_cut() -> None:
    """On its own calibration frames the folded model's F1 at 0.5 is the best F1 over every cut."""
    model = _model()
    xyz = torch.rand(4, 64, 3) * 0.03
    feats = torch.randn(4, 64, CFG.in_channels)
    with torch.no_grad():
        p0, _ = model(xyz, feats)
        gt = (p0 + 0.3 * torch.randn_like(p0) > float(torch.quantile(p0, 0.6))).float().numpy()
        t = best_f1_threshold(p0.numpy(), gt)
        fold_threshold(model, t)
        p1, _ = model(xyz, feats)

    def f1(pred: np.ndarray) -> float:
        tp = float((pred & (gt >= 0.5)).sum())
        return 2 * tp / (pred.sum() + (gt >= 0.5).sum())

    best = max(f1(p0.numpy() >= c) for c in np.unique(p0.numpy()))
    assert f1(p1.numpy() >= 0.5) == pytest.approx(best)
    assert f1(p1.numpy() >= 0.5) > f1(p0.numpy() >= 0.5)  # the unfolded head's 0.5 misses it here


def test_threshold_outside_the_unit_interval_refused() -> None:
    with pytest.raises(ValueError, match="decision threshold"):
        fold_threshold(_model(), 1.0)


@pytest.mark.parametrize("fold", [True, False])
def test_calibrate_folds_the_chosen_cut_only_when_asked(monkeypatch, fold: bool) -> None:
    """train.fold_threshold on: the head shifted by -logit(chosen), the model decides at 0.5; off: the head as it
    was, the model decides at the chosen cut. Either way the chosen cut is the max-F1 one of these frames."""
    from learning import fit
    from learning.clouds import Sample
    from learning.variants import VARIANTS
    from schemas.params.train import TrainParams

    rng = np.random.default_rng(0)
    prob = rng.uniform(0.0, 1.0, (6, CFG.n_tool)).astype(np.float32)
    gt = (prob + rng.normal(0.0, 0.2, prob.shape) > 0.7).astype(np.float32)
    samples = [
        Sample(np.zeros((CFG.n_tool, 3), np.float32), None, g, np.zeros((CFG.n_tool, 3), np.float32)) for g in gt
    ]
    monkeypatch.setattr(fit, "build_samples", lambda *a, **k: samples)
    monkeypatch.setattr(fit, "iterate_batches", lambda s, b: None)
    monkeypatch.setattr(fit, "predict_batches", lambda m, b, d: (prob, np.zeros((6, CFG.n_tool, 3), np.float32)))
    model = _model()
    bias = model.prob_head.out.bias.detach().clone()
    p = TrainParams(fold_threshold=fold)
    cal = fit.calibrate(model, VARIANTS["aligned"], CFG, [None] * 6, np.arange(6), 2, "cpu", p, rng)  # type: ignore[list-item]
    chosen = best_f1_threshold(prob, gt)
    assert cal.chosen == pytest.approx(chosen) and 0.0 < chosen < 1.0
    shift = float(bias - model.prob_head.out.bias.detach())
    if fold:
        assert cal.threshold == 0.5 and shift == pytest.approx(math.log(chosen / (1.0 - chosen)), abs=1e-6)
    else:
        assert cal.threshold == pytest.approx(chosen) and shift == 0.0
