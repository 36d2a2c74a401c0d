"""train: training samples per second of the contact-field model at batch 32 (appendix network).

Rows (each a ratio measured in this run, on the same 32 default-sized samples of 894 points):
- `train (batch 32)`: the stage's step — fresh augmentation of indexed samples (stage-1 ranges, indices
  kept: rigid motions preserve them), collation, forward, the paper's loss, backward, AdamW — against
  bare torch forward + backward + AdamW of the same model on an already collated batch with a plain
  MSE (target >= 0.9: the loader and the loss cost little beside the network).
- `train vs reference`: the same step against the path the stage took before (`train[reference]`: amax pooling,
  indices recomputed for every augmented sample by the old farthest point sampling and ball query, 1x1
  Conv2d/Conv1d layout on (B, C, K, M), one thread,
  NaN-filled buffers of deterministic mode, glibc's default allocator: measured in a fresh process of its own,
  since the stage's processes now keep freed memory, pipeline/memory.py), target >= 3.
- `train cuda (batch 32)`: the stage's step on a GPU against bare torch there; skipped with its
  reason on a machine without CUDA.
The breakdown (`breakdown_s` in bench/out/train.json) times each part of the stage's step once per
repeat: indices (what the reference pays per step), augmentation, collation, forward, backward, optimizer.
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from bench._common import Timing, compare, row

BATCH = 32


def _samples(n: int) -> list:
    from learning.clouds import make_sample

    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        tool = np.c_[rng.uniform(-0.03, 0.03, (256, 2)), rng.uniform(0.0, 0.01, 256)]
        env = np.c_[rng.uniform(-0.1, 0.1, (512, 2)), np.zeros(512)]
        markers = np.c_[rng.uniform(-0.01, 0.01, (126, 2)), np.full(126, 0.05)]
        contact = (tool[:, 2] < 0.002).astype(np.float32)
        force = np.zeros((256, 3), np.float32)
        force[:, 2] = 0.05 * contact
        out.append(make_sample(tool, env, markers, rng.normal(0, 0.1, (5, 2, 63, 3)), contact, force))
    return out


@contextlib.contextmanager
def _training_mode(threads: int, fill: bool) -> Iterator[None]:
    """learning.train's deterministic mode at a thread count, NaN-filling on or off."""
    import torch

    from learning.train import deterministic_mode

    prev = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        with deterministic_mode(fill):
            yield
    finally:
        torch.set_num_threads(prev)


def _reference_fps(xyz: Any, m: int) -> Any:
    """learning.ops.farthest_point_sample as the old path ran it: differences summed over a trailing
    axis of size 3 (the same picks, about ten times slower)."""
    import torch

    batch = torch.arange(xyz.shape[0])
    far = torch.zeros(xyz.shape[0], dtype=torch.long)
    dist = torch.full(xyz.shape[:2], float("inf"), dtype=xyz.dtype)
    picks = []
    for _ in range(m):
        picks.append(far)
        dist = torch.minimum(dist, ((xyz - xyz[batch, far].unsqueeze(1)) ** 2).sum(-1))
        far = dist.argmax(-1)
    return torch.stack(picks, dim=1)


def _reference_ball_query(radius: float, nsample: int, xyz: Any, new_xyz: Any) -> Any:
    """learning.ops.ball_query as the old path ran it: the matmul-expansion distances, then a top-k of
    int32 keys over every centre's (N,) row."""
    import torch

    from learning.ops import square_distance

    n = xyz.shape[1]
    d2 = square_distance(new_xyz, xyz)
    key = torch.where(d2 <= radius * radius, torch.arange(n, dtype=torch.int32), n)
    group = key.topk(min(nsample, n), dim=-1, largest=False, sorted=True).values.long()
    first = torch.where(group[..., :1] == n, d2.argmin(-1, keepdim=True), group[..., :1])
    return torch.where(group == n, first, group)


@contextlib.contextmanager
def _reference_indices() -> Iterator[None]:
    from learning import ops

    saved = ops.farthest_point_sample, ops.ball_query
    # the old sampling and ball query (the stage's own now run compiled, learning/kernels.py)
    ops.farthest_point_sample, ops.ball_query = _reference_fps, _reference_ball_query
    try:
        yield
    finally:
        ops.farthest_point_sample, ops.ball_query = saved


def _conv_layout(model: Any) -> None:
    """Run every SharedMLP of `model` as the 1x1 convolutions of the old layout (same weights), and its
    max-pools as `amax`, as the old path did.

    The reference path: channels-first (B, C, *spatial) tensors through conv + BatchNorm + ReLU.
    """
    import torch
    import torch.nn.functional as F

    from learning import pointnet2
    from learning.pointnet2 import GlobalAbstraction, SetAbstraction, SharedMLP

    def forward(self: SharedMLP, x: torch.Tensor) -> torch.Tensor:
        y = x.movedim(-1, 1)  # (B, C, ...) as the old modules permuted their inputs
        mods = list(self.layers)
        for lin, bn in zip(mods[0::3], mods[1::3], strict=True):
            w = lin.weight.view(*lin.weight.shape, *([1] * (y.dim() - 2)))
            conv = F.conv2d if y.dim() == 4 else F.conv1d
            y = F.batch_norm(
                conv(y, w), bn.running_mean, bn.running_var, bn.weight, bn.bias, bn.training, bn.momentum, bn.eps
            )
            y = F.relu(y, inplace=True)
        return y.movedim(1, -1)

    def abstraction(self: SetAbstraction | GlobalAbstraction, *args: torch.Tensor) -> Any:
        saved, pointnet2.max_pool = pointnet2.max_pool, torch.amax
        try:
            return type(self).forward(self, *args)
        finally:
            pointnet2.max_pool = saved

    for m in model.modules():
        if isinstance(m, SharedMLP):
            m.forward = forward.__get__(m)
        elif isinstance(m, SetAbstraction | GlobalAbstraction):
            m.forward = abstraction.__get__(m)


def _stage_step(
    model: Any,
    opt: Any,
    base: list,
    aug: Any,
    rng: np.random.Generator,
    net: Any,
    reindex: bool,
    device: str = "cpu",
    parts: dict[str, list[float]] | None = None,
) -> Callable[[], None]:
    """One optimizer step of the stage on fresh augmentations of `base` (indices recomputed if reindex)."""
    import torch

    from learning.clouds import augment, collate, with_indices
    from learning.losses import LossConfig
    from learning.train import batch_loss

    loss_cfg = LossConfig()

    def lap(name: str, t0: float) -> float:
        if device != "cpu":
            torch.cuda.synchronize()
        t1 = time.perf_counter()
        if parts is not None:
            parts.setdefault(name, []).append(t1 - t0)
        return t1

    def step() -> None:
        t = time.perf_counter()
        moved = [augment(s, aug, rng) for s in base]
        t = lap("augmentation", t)
        if reindex:
            moved = [with_indices(s, net) for s in moved]
            t = lap("indices", t)
        batch = collate(moved).to(device)
        t = lap("collation", t)
        terms = batch_loss(model, batch, loss_cfg)
        t = lap("forward", t)
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        t = lap("backward", t)
        opt.step()
        lap("optimizer", t)

    return step


def _bare_step(model: Any, opt: Any, fixed: Any) -> Callable[[], None]:
    from learning.pointnet2 import tool_points

    def step() -> None:
        logits, force = model.forward_raw(fixed.xyz, fixed.feats, fixed.indices)
        loss = ((tool_points(logits) - fixed.prob) ** 2).mean() + ((tool_points(force) - fixed.force) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step


def _setup(device: str) -> tuple[Any, Any, list, Any, Any]:
    import torch

    from learning.clouds import collate, index_samples
    from learning.net_config import NetConfig
    from learning.pointnet2 import ContactFieldNet

    torch.manual_seed(0)
    net = NetConfig()
    model = ContactFieldNet(net).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    base = index_samples(_samples(BATCH), net)
    return net, model, base, opt, collate(base).to(device)


def _cuda_row() -> tuple[dict[str, Any] | None, str]:
    import torch

    from learning.clouds import Augment

    if not torch.cuda.is_available():
        return None, "skipped: torch sees no CUDA device on this machine"
    net, model, base, opt, fixed = _setup("cuda")
    with _training_mode(torch.get_num_threads(), False):
        ours = _stage_step(model, opt, base, Augment(), np.random.default_rng(1), net, False, "cuda")

        def synced(fn: Callable[[], None]) -> Callable[[], None]:
            def call() -> None:
                fn()
                torch.cuda.synchronize()

            return call

        t_ours, t_raw = compare(synced(ours), synced(_bare_step(model, opt, fixed)), repeats=5, min_time=0.5)
    return row(
        "train cuda (batch 32)", "samples/s", BATCH / t_ours.wall, BATCH / t_raw.wall, target=0.9
    ), torch.cuda.get_device_name(0)


def reference_timing() -> dict[str, Any]:
    """The reference step's timing (`train[reference]`), in this process as it is (call it in a fresh one)."""
    from learning.clouds import Augment

    ref_net, ref_model, ref_base, ref_opt, _ = _setup("cpu")
    _conv_layout(ref_model)
    with _training_mode(1, True), _reference_indices():
        reference = _stage_step(ref_model, ref_opt, ref_base, Augment(), np.random.default_rng(1), ref_net, True)
        t_ref, _ = compare(reference, lambda: None, repeats=3, min_time=0.5)
    return t_ref.as_dict()


def _reference_in_fresh_process() -> Timing:
    code = "import json; from bench.train import reference_timing; print(json.dumps(reference_timing()))"
    res = subprocess.run(
        [sys.executable, "-c", code],
        cwd=Path(__file__).resolve().parent.parent,
        capture_output=True,
        text=True,
        check=True,
    )
    d = json.loads(res.stdout.strip().splitlines()[-1])
    return Timing(d["wall_s"], d["cpu_s"], d["repeats"], d["calls_per_repeat"], tuple(d["wall_samples_s"]))


def run() -> dict[str, Any]:
    import torch

    from learning.clouds import Augment
    from pipeline.memory import retain_freed_memory
    from schemas.params import Params

    retain_freed_memory()  # as every stage process does
    threads = torch.get_num_threads()  # the stage's default (train.threads: 0)
    aug = Augment()
    net, model, base, opt, fixed = _setup("cpu")
    parts: dict[str, list[float]] = {}
    with _training_mode(threads, False):
        ours = _stage_step(model, opt, base, aug, np.random.default_rng(1), net, False, parts=parts)
        t_ours, t_raw = compare(ours, _bare_step(model, opt, fixed), repeats=3, min_time=0.5)
        # the indices the reference recomputes each step, timed once per repeat in the current layout
        _stage_step(model, opt, base, aug, np.random.default_rng(2), net, True, parts=parts)()

    t_ref = _reference_in_fresh_process()

    sps, sps_raw, sps_ref = BATCH / t_ours.wall, BATCH / t_raw.wall, BATCH / t_ref.wall
    rows = [
        row("train (batch 32)", "samples/s", sps, sps_raw, target=0.9),
        row("train vs reference", "samples/s", sps, sps_ref, target=3.0),
    ]
    cuda, cuda_note = _cuda_row()
    if cuda is not None:
        rows.append(cuda)
    frames, epochs = Params().train.sim.frames, Params().train.sim.epochs
    breakdown = {k: float(np.median(v)) for k, v in parts.items()}
    return {
        "rows": rows,
        "torch_threads": threads,
        "step_s": {"ours": t_ours.as_dict(), "raw": t_raw.as_dict(), "reference": t_ref.as_dict()},
        "breakdown_s": breakdown,
        "cuda": cuda_note,
        "default_sim_stage_s": frames * epochs / sps,
        "note": (
            f"{threads} threads; step {t_ours.wall:.2f} s ("
            + ", ".join(f"{k} {v:.3f}" for k, v in breakdown.items())
            + f"); reference {t_ref.wall:.2f} s; the default sim stage ({frames} frames x {epochs} epochs) "
            f"takes {frames * epochs / sps:.0f} s of steps; cuda: {cuda_note}"
        ),
    }
