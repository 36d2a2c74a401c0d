"""train: training samples per second of the contact-field model at batch 32 (appendix network, CPU).

Ours: one full training step of the stage's loop for a batch of 32 default-sized samples (894 points):
augmentation (stage-1 ranges), sampling/grouping indices (FPS, ball query, 3-NN), collation, forward,
the seed's loss, backward, AdamW. Raw: forward + backward + AdamW of the same torch model on the same,
already indexed and collated batch with a plain MSE — what torch alone costs. The share of the step
spent in sampling/grouping is reported, and the time per epoch of the default config (params.yaml
train.sim.frames) follows from the throughput.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from bench._common import compare, row

BATCH = 32


def _samples(n: int) -> list:
    from learning.data import make_sample

    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        tool = np.c_[rng.uniform(-0.03, 0.03, (256, 2)), rng.uniform(0.0, 0.01, 256)]
        env = np.c_[rng.uniform(-0.1, 0.1, (512, 2)), np.zeros(512)]
        markers = np.c_[rng.uniform(-0.01, 0.01, (126, 2)), np.full(126, 0.05)]
        contact = (tool[:, 2] < 0.002).astype(np.float32)
        force = np.zeros((256, 3), np.float32)
        force[:, 2] = contact
        out.append(make_sample(tool, env, markers, rng.normal(0, 0.1, (5, 2, 63, 3)), contact, force))
    return out


def run() -> dict[str, Any]:
    import torch

    from learning.data import Augment, augment, collate, with_indices
    from learning.losses import LossConfig, total_loss
    from learning.pointnet2 import ContactFieldNet, NetConfig, tool_points
    from schemas.params import Params

    torch.manual_seed(0)
    net = NetConfig()
    model = ContactFieldNet(net)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    base = _samples(BATCH)
    aug, rng, loss_cfg = Augment.stage1(), np.random.default_rng(1), LossConfig()
    fixed = collate([with_indices(s, net) for s in base])
    index_time: list[float] = []

    def ours() -> None:
        t0 = time.perf_counter()
        batch = collate([with_indices(augment(s, aug, rng), net) for s in base])
        index_time.append(time.perf_counter() - t0)
        prob, force = model(batch.xyz, batch.feats, batch.indices)
        loss = total_loss(tool_points(prob), tool_points(force), batch.prob, batch.force, loss_cfg)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    def raw() -> None:
        prob, force = model(fixed.xyz, fixed.feats, fixed.indices)
        loss = ((tool_points(prob) - fixed.prob) ** 2).mean() + ((tool_points(force) - fixed.force) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    t_ours, t_raw = compare(ours, raw, repeats=3, min_time=0.5)
    share = float(np.median(index_time)) / t_ours.wall
    sps_ours, sps_raw = BATCH / t_ours.wall, BATCH / t_raw.wall
    frames = Params().train.sim.frames
    return {
        "rows": [row("train (batch 32)", "samples/s", sps_ours, sps_raw)],
        "torch_threads": torch.get_num_threads(),
        "step_s": {"ours": t_ours.as_dict(), "raw": t_raw.as_dict()},
        "sampling_grouping_share": share,
        "default_epoch_s": frames / sps_ours,
        "note": f"{share:.0%} of a step is sampling/grouping + augmentation + collation; "
                f"a default sim epoch ({frames} frames) takes {frames / sps_ours:.1f} s",
    }
