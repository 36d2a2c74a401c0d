"""The force gain: the least-squares scale, never worse than the unscaled head on its own frames,
folded exactly into the network's predictions."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learning.force_gain import least_squares_gain, median_gain, scale_force_head
from learning.pointnet2 import ContactFieldNet
from tests.learning.nets import SMALL_NET


def test_gain_recovers_a_known_scale_and_never_raises_the_error() -> None:
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(20, 256, 3))
    assert least_squares_gain(2.5 * gt, gt) == pytest.approx(0.4)  # a head 2.5x too strong
    assert least_squares_gain(np.zeros_like(gt), gt) == 1.0
    assert least_squares_gain(-gt, gt) == 0.0  # anti-correlated: no force beats it
    for _ in range(5):
        pred = 3.0 * gt + rng.normal(size=gt.shape) * 4.0  # right place, too large, noisy
        s = least_squares_gain(pred, gt)
        raw, scaled = np.sum((pred - gt) ** 2), np.sum((s * pred - gt) ** 2)
        assert scaled <= raw and scaled <= np.sum(gt**2)  # never worse than unscaled nor than zero
    with pytest.raises(ValueError, match="same shape"):
        least_squares_gain(gt[:, :10], gt)


def test_median_gain_is_not_set_by_one_tool_with_huge_predictions() -> None:
    """Three tools: on two the head is 2x too strong, on the third it predicts 300x the truth (what one
    demo scraper draws from every model). The pooled fit follows the third; the median, the other two.
    Never above 1: the gain only shrinks."""
    rng = np.random.default_rng(1)
    gt = rng.normal(size=(30, 64, 3))
    pred = 2.0 * gt
    pred[20:] = 300.0 * gt[20:]
    groups = np.repeat([4, 9, 2], 10)
    assert least_squares_gain(pred, gt) < 0.01
    assert median_gain(pred, gt, groups) == pytest.approx(0.5)
    assert median_gain(pred[:10], gt[:10], groups[:10]) == pytest.approx(least_squares_gain(pred[:10], gt[:10]))
    # two groups: the geometric mean of their gains; a head too weak everywhere is left as it is
    assert median_gain(pred[10:], gt[10:], groups[10:]) == pytest.approx(np.sqrt(0.5 / 300.0))
    assert median_gain(0.5 * gt, gt, groups) == 1.0
    with pytest.raises(ValueError, match="one group per frame"):
        median_gain(pred, gt, groups[:5])


def test_scaling_the_head_scales_every_prediction() -> None:
    cfg = SMALL_NET
    torch.manual_seed(0)
    model = ContactFieldNet(cfg).eval()
    torch.nn.init.normal_(model.force_head.out.bias)  # a nonzero bias must scale too
    xyz = torch.rand(2, 64, 3) * 0.03
    feats = torch.zeros(2, 64, cfg.in_channels)
    with torch.no_grad():
        p0, f0 = model(xyz, feats)
        scale_force_head(model, 0.3)
        p1, f1 = model(xyz, feats)
    assert torch.equal(p0, p1)
    assert torch.allclose(f1, 0.3 * f0, atol=1e-6)
    with pytest.raises(ValueError, match="force gain"):
        scale_force_head(model, float("nan"))
