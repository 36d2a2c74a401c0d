"""Losses: focal (soft-label, alpha on positives), BCE, magnitude weights, direction, total."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from learning.losses import (
    LossConfig,
    bce_loss,
    direction_loss,
    focal_loss,
    magnitude_loss,
    magnitude_weights,
    optimal_constant,
    total_loss,
)


def test_focal_gamma0_alpha_half_is_half_bce() -> None:
    torch.manual_seed(0)
    p, y = torch.rand(100).clamp(0.01, 0.99), torch.rand(100)
    ref = F.binary_cross_entropy(p, y)
    torch.testing.assert_close(focal_loss(p, y, gamma=0.0, alpha=0.5), 0.5 * ref)
    z = torch.logit(p)
    torch.testing.assert_close(focal_loss(z, y, gamma=0.0, alpha=0.5, from_logits=True), 0.5 * ref)
    torch.testing.assert_close(bce_loss(z, y, from_logits=True), ref)


def test_alpha_weights_positives_nine_times_negatives() -> None:
    pos = focal_loss(torch.tensor([0.7]), torch.tensor([1.0]))  # error 0.3 on a positive
    neg = focal_loss(torch.tensor([0.3]), torch.tensor([0.0]))  # error 0.3 on a negative
    torch.testing.assert_close(pos / neg, torch.tensor(9.0))
    # and the focusing term: (1 - p_t)^0.75 log p_t with p_t = 0.7
    torch.testing.assert_close(pos, torch.tensor(-0.9 * 0.3**0.75 * math.log(0.7)))


def test_soft_label_minimum_at_the_label() -> None:
    p = torch.linspace(0.01, 0.99, 99)
    y = torch.full_like(p, 0.3)
    per_p = torch.stack([focal_loss(pi[None], yi[None], gamma=0.0, alpha=0.5) for pi, yi in zip(p, y, strict=True)])
    assert abs(float(p[per_p.argmin()]) - 0.3) < 1e-3


def test_focal_is_finite_for_saturated_logits() -> None:
    z = torch.tensor([-100.0, 100.0, 0.0], requires_grad=True)
    loss = focal_loss(z, torch.tensor([1.0, 0.0, 0.5]), from_logits=True)
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(z.grad).all()


def test_magnitude_weights_clip_to_one_and_three() -> None:
    mags = torch.tensor([0.0, 0.5, math.e - 1.0, 5.0, math.e**3 - 1.0, 100.0])
    f = torch.stack([mags, torch.zeros(6), torch.zeros(6)], -1)
    w = magnitude_weights(f)
    torch.testing.assert_close(w, torch.tensor([1.0, 1.0, 1.0, math.log(6.0), 3.0, 3.0]))
    pred = torch.zeros_like(f)
    torch.testing.assert_close(magnitude_loss(pred, f), (w * mags**2).mean())
    # the direction of the prediction does not matter, only its norm
    torch.testing.assert_close(magnitude_loss(torch.flip(f, [-1]), f), torch.tensor(0.0))


def test_direction_loss_parallel_antiparallel_and_threshold() -> None:
    g = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.004, 0.0, 0.0]])
    assert float(direction_loss(2 * g, g)) < 1e-6
    torch.testing.assert_close(direction_loss(-g[:2], g[:2]), torch.tensor(2.0))
    # the 4 mN point is ignored whatever its prediction
    pred = torch.stack([g[0], g[1], -g[2]])
    assert float(direction_loss(pred, g)) < 1e-6
    # no point above 5 mN: zero, and still differentiable
    small = torch.randn(4, 3, requires_grad=True)
    d = direction_loss(small, torch.full((4, 3), 1e-3))
    d.backward()
    assert float(d.detach()) == 0.0 and small.grad is not None


def test_total_uses_the_lambdas_and_variants() -> None:
    rng = np.random.default_rng(0)
    z = torch.from_numpy(rng.normal(size=(2, 10))).float()
    y = torch.from_numpy(rng.random((2, 10))).float()
    fp = torch.from_numpy(rng.normal(size=(2, 10, 3))).float()
    fg = torch.from_numpy(rng.normal(size=(2, 10, 3))).float()
    t = total_loss(z, fp, y, fg, LossConfig())
    want = 1.0 * t["prob"] + 2.0 * (1.5 * t["mag"] + 1.0 * t["dir"])
    torch.testing.assert_close(t["total"], want)
    torch.testing.assert_close(t["prob"], focal_loss(z, y, 0.75, 0.9, from_logits=True))
    no_prob = total_loss(z, fp, y, fg, LossConfig(use_prob=False))
    torch.testing.assert_close(no_prob["total"], 2.0 * t["force"])
    bce = total_loss(z, fp, y, fg, LossConfig(prob_loss="bce"))
    torch.testing.assert_close(bce["prob"], F.binary_cross_entropy_with_logits(z, y))


def test_optimal_constant_is_where_the_constant_prediction_stops_improving() -> None:
    y = np.zeros(1000)
    y[:30] = 1.0  # a 3 % contact rate
    p = optimal_constant(y)
    # focal alpha 0.9 on positives: far above the base rate, and the loss is flat there
    assert 0.25 < p < 0.35
    pt = torch.tensor(p, dtype=torch.float64, requires_grad=True)
    focal_loss(pt.expand(1000), torch.as_tensor(y)).backward()
    assert abs(float(pt.grad)) < 1e-4
    assert optimal_constant(y, LossConfig(prob_loss="bce")) == pytest.approx(0.03)  # BCE: the mean label
    # soft labels count by their value
    assert optimal_constant(np.full(100, 0.5), LossConfig(prob_loss="bce")) == pytest.approx(0.5)
