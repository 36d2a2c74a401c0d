"""The appendix network can fit a 4-frame batch: F1 > 0.93 (at its best cut) and near-zero force MSE in a fixed
budget."""

from __future__ import annotations

import numpy as np
import torch

from learning.clouds import Sample, collate, make_sample, with_indices
from learning.losses import LossConfig, total_loss
from learning.metrics import f1_pooled, force_mse
from learning.net_config import NetConfig
from learning.pointnet2 import ContactFieldNet, tool_points
from learning.threshold import best_f1_threshold

STEPS = 150


def _frame(rng: np.random.Generator) -> Sample:
    """A flat tool hovering over a table; points under 2 mm are in contact and carry 1 N straight up."""
    tool = np.c_[rng.uniform(-0.03, 0.03, (256, 2)), rng.uniform(0.0, 0.01, 256)]
    env = np.c_[rng.uniform(-0.05, 0.05, (512, 2)), np.zeros(512)]
    markers = np.c_[rng.uniform(-0.01, 0.01, (126, 2)), np.full(126, 0.05)]
    history = rng.normal(0, 1.0, (5, 2, 63, 3))
    contact = (tool[:, 2] < 0.002).astype(np.float32)
    force = np.zeros((256, 3), np.float32)
    force[:, 2] = contact
    return with_indices(make_sample(tool, env, markers, history, contact, force), NetConfig())


def test_four_frames_overfit_with_the_appendix_network() -> None:
    torch.manual_seed(0)
    batch = collate([_frame(np.random.default_rng(i)) for i in range(4)])
    model = ContactFieldNet(NetConfig())
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=0.0)
    cfg = LossConfig()
    for _ in range(STEPS):
        logits, force = model.forward_raw(batch.xyz, batch.feats, batch.indices)
        loss = total_loss(tool_points(logits), tool_points(force), batch.prob, batch.force, cfg, from_logits=True)[
            "total"
        ]
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    with torch.no_grad():
        prob, force = model(batch.xyz, batch.feats, batch.indices)
    assert batch.xyz.shape == (4, 894, 3) and batch.feats.shape == (4, 894, 16)
    p, f = tool_points(prob).numpy(), tool_points(force).numpy()
    assert p.shape == (4, 256) and f.shape == (4, 256, 3)
    # the contact head separates the four frames' points (F1 at the best cut), and the paper's 0.5 is
    # close behind (the prior-initialised head climbs towards the positives from p = 0.02)
    assert f1_pooled(p, batch.prob.numpy(), best_f1_threshold(p, batch.prob.numpy())) > 0.93  # 0.948 measured
    assert f1_pooled(p, batch.prob.numpy()) > 0.85  # 0.889 measured
    assert force_mse(f, batch.force.numpy()) < 0.02  # N^2, against a mean |f_gt|^2 of ~0.2
