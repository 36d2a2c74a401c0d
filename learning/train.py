"""Training loop of the contact-field network (paper appendix "Contact Field Training Schedule").

AdamW + ReduceLROnPlateau (on the validation loss when there is one, else the training loss), after a
linear lr warm-up over the first `warmup_steps` optimizer steps (small batches start from a random
network; the paper's batch 320 does not need one). Stage 1 (sim) trains from scratch; stage 2 (real
alignment) fine-tunes from the stage-1 state_dict.

What `train` returns is what gets saved and evaluated: the best epoch's weights (the last without
validation) with their BatchNorm
statistics recalibrated over the training set (`recalibrate_batchnorm`). A few dozen steps at BN
momentum 0.1 leave the running variances far from the batch variances the weights were trained with,
and eval-mode outputs then collapse to the head's bias (docs/decisions.md).

Deterministic on CPU given the seed, a deterministic loader and a fixed thread count: the run seeds
torch and turns on deterministic algorithms for its duration (restoring the caller's settings).
The loss is computed on the tool points only: the first T points, T = the labels' length.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from learning.clouds import Batch
from learning.losses import LossConfig, total_loss
from learning.pointnet2 import ContactFieldNet

#: loader_fn(split, epoch) -> batches; split is "train" or "val" (an empty iterable: no validation).
#: The epoch lets the loader reshuffle/augment deterministically (e.g. rng seeded by (seed, epoch)).
LoaderFn = Callable[[str, int], Iterable[Batch]]
LogFn = Callable[[dict[str, Any]], None]
TERMS = ("prob", "mag", "dir", "total")


@dataclass(frozen=True)
class OptimConfig:
    lr: float = 1e-4
    weight_decay: float = 1e-2  # AdamW's default; the paper does not give one
    plateau_patience: int = 10
    plateau_factor: float = 0.5
    min_lr: float = 0.0
    grad_clip: float | None = None  # max gradient norm, None: no clipping
    warmup_steps: int = 0  # linear lr ramp over the first optimizer steps
    # optimizer step from which the weights are averaged (stochastic weight averaging at the constant
    # lr; None: the last weights). The average, with recalibrated BatchNorm, is the trained model.
    average_from: int | None = None
    # weight of the trained weights against the starting ones in the model returned (WiSE-FT,
    # Wortsman et al. 2022): (1 - w) start + w trained, statistics too; 1: the trained weights
    fine_tune_weight: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.fine_tune_weight <= 1.0:
            raise ValueError(f"fine_tune_weight must be in (0, 1], got {self.fine_tune_weight}")


@dataclass
class History:
    """Per-epoch losses for plotting; val_* are NaN when the loader has no validation split."""

    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    lr: list[float] = field(default_factory=list)
    train_terms: list[dict[str, float]] = field(default_factory=list)
    val_terms: list[dict[str, float]] = field(default_factory=list)
    best_epoch: int = -1
    best_loss: float = math.inf
    best_state: dict[str, torch.Tensor] | None = field(default=None, repr=False)


def batch_loss(model: ContactFieldNet, batch: Batch, loss_cfg: LossConfig) -> dict[str, torch.Tensor]:
    """Loss terms of one batch (already on the model's device), on its tool points."""
    if batch.prob is None or batch.force is None:
        raise ValueError("training batches need prob and force labels")
    logits, force = model.forward_raw(batch.xyz, batch.feats, batch.indices, batch.tactile)
    t = batch.prob.shape[1]
    return total_loss(logits[:, :t], force[:, :t], batch.prob, batch.force, loss_cfg, from_logits=True)


class _Warmup:
    """Linear lr warm-up: step k of the first n runs at (k + 1) / n of the lr the scheduler set."""

    def __init__(self, opt: torch.optim.Optimizer, steps: int, after_step: Callable[[int], None] | None = None) -> None:
        self.opt, self.steps, self.count, self.after_step = opt, steps, 0, after_step

    def step(self) -> None:
        """Run one optimizer step at the warm-up lr (the scheduler's own lr is restored after), then
        the after_step hook with the step's index."""
        if self.count >= self.steps:
            self.opt.step()
        else:
            frac = (self.count + 1) / self.steps
            base = [g["lr"] for g in self.opt.param_groups]
            for g in self.opt.param_groups:
                g["lr"] *= frac
            self.opt.step()
            for g, lr in zip(self.opt.param_groups, base, strict=True):
                g["lr"] = lr
        if self.after_step is not None:
            self.after_step(self.count)
        self.count += 1


@torch.no_grad()
def interpolate_weights(model: nn.Module, start: Mapping[str, torch.Tensor], weight: float) -> None:
    """model's floating-point parameters and buffers := (1 - weight) start + weight model (in place);
    integer buffers (BatchNorm's batch counts) stay the model's."""
    for name, value in model.state_dict().items():
        if value.is_floating_point():
            value.mul_(weight).add_(start[name].to(value.device), alpha=1.0 - weight)


class _WeightAverage:
    """Equal-weight average of the model's parameters over the optimizer steps from `start` on
    (torch.optim.swa_utils.AveragedModel); BatchNorm statistics are recalibrated afterwards anyway.

    Why: at the demo's constant lr the last iterate of 64 steps is one noisy draw around where the
    run is heading, and how its contact probabilities sit against 0.5 changed from run to run."""

    def __init__(self, model: nn.Module, start: int | None) -> None:
        self.model, self.start = model, start
        self.avg = torch.optim.swa_utils.AveragedModel(model) if start is not None else None

    def update(self, step: int) -> None:
        if self.avg is not None and step >= self.start:
            self.avg.update_parameters(self.model)

    @torch.no_grad()
    def load_into(self, model: nn.Module) -> bool:
        """Copy the averaged parameters into model; False (model untouched) when nothing was averaged."""
        if self.avg is None or int(self.avg.n_averaged) == 0:
            return False
        for p, q in zip(model.parameters(), self.avg.module.parameters(), strict=True):
            p.copy_(q)
        return True


def _run_epoch(
    model: ContactFieldNet,
    batches: Iterable[Batch],
    loss_cfg: LossConfig,
    device: torch.device,
    opt: _Warmup | None,
    grad_clip: float | None,
) -> dict[str, float] | None:
    """One pass; trains when given an optimizer. Sample-weighted mean of each term, None if empty."""
    sums = dict.fromkeys(TERMS, 0.0)
    count = 0
    model.train(opt is not None)
    with torch.set_grad_enabled(opt is not None):
        for batch in batches:
            b = batch.to(device)
            terms = batch_loss(model, b, loss_cfg)
            if opt is not None:
                opt.opt.zero_grad(set_to_none=True)
                terms["total"].backward()
                if grad_clip is not None:
                    nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
                opt.step()
            for k in TERMS:
                sums[k] += float(terms[k].detach()) * b.size
            count += b.size
    return None if count == 0 else {k: v / count for k, v in sums.items()}


def train(
    model: ContactFieldNet,
    loader_fn: LoaderFn,
    loss_cfg: LossConfig,
    optim_cfg: OptimConfig,
    epochs: int,
    device: str | torch.device = "cpu",
    seed: int = 0,
    log_fn: LogFn | None = None,
    init_state: Mapping[str, torch.Tensor] | None = None,
    calibration: Callable[[], Iterable[Batch]] | None = None,
) -> History:
    """Train `model` in place for `epochs`; on return the model holds the best epoch's weights with
    recalibrated BatchNorm statistics (also in `History.best_state`): the model to save and evaluate.

    init_state: a state_dict to start from (stage-2 fine-tuning from the stage-1 checkpoint).
    calibration: the batches the BatchNorm statistics are recalibrated over; None: one more pass of the
    training loader (augmented like every epoch: the weights were trained on augmented batch
    statistics, and un-augmented clouds, with their smaller spread of absolute positions, would
    rescale what SA3 sees).
    optim_cfg.fine_tune_weight < 1: the weights returned, BatchNorm statistics included, are interpolated
    towards the ones the run started from, after the recalibration (docs/decisions.md #35).
    The best epoch is the one with the lowest validation loss; without validation it is the last one
    (a training loss averaged over changing weights and fresh augmentations picks early, undertrained
    epochs of a short run).
    """
    dev = torch.device(device)
    with deterministic_mode():
        torch.manual_seed(seed)
        if init_state is not None:
            model.load_state_dict(init_state)
        model.to(dev)
        start = (
            {k: v.detach().clone() for k, v in model.state_dict().items()} if optim_cfg.fine_tune_weight < 1.0 else None
        )
        opt = torch.optim.AdamW(model.parameters(), lr=optim_cfg.lr, weight_decay=optim_cfg.weight_decay)
        average = _WeightAverage(model, optim_cfg.average_from)
        warm = _Warmup(opt, optim_cfg.warmup_steps, average.update)
        sched = torch.optim.lr_scheduler.ReduceLROnPlateau(
            opt,
            mode="min",
            factor=optim_cfg.plateau_factor,
            patience=optim_cfg.plateau_patience,
            min_lr=optim_cfg.min_lr,
        )
        hist = History()
        nan_terms = dict.fromkeys(TERMS, float("nan"))
        for epoch in range(epochs):
            tr = _run_epoch(model, loader_fn("train", epoch), loss_cfg, dev, warm, optim_cfg.grad_clip)
            if tr is None:
                raise ValueError(f"epoch {epoch}: the train loader yielded no batch")
            va = _run_epoch(model, loader_fn("val", epoch), loss_cfg, dev, None, None)
            monitor = va["total"] if va is not None else tr["total"]
            hist.lr.append(opt.param_groups[0]["lr"])
            sched.step(monitor)
            hist.train_loss.append(tr["total"])
            hist.val_loss.append(va["total"] if va is not None else float("nan"))
            hist.train_terms.append(tr)
            hist.val_terms.append(va or nan_terms)
            if va is None or monitor < hist.best_loss:
                hist.best_epoch, hist.best_loss = epoch, monitor
                hist.best_state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
            if log_fn is not None:
                log_fn({"epoch": epoch, "lr": hist.lr[-1], "train": tr, "val": va})
        if average.load_into(model):
            hist.best_epoch = epochs - 1  # the average of the last steps, whatever validation said
        elif hist.best_state is not None:
            model.load_state_dict(hist.best_state)
        recalibrate_batchnorm(
            model,
            calibration() if calibration is not None else loader_fn("train", epochs),
            dev,
            max_samples=RECALIBRATION_SAMPLES,
        )
        if start is not None:  # both ends hold statistics that match their weights: interpolated with them
            interpolate_weights(model, start, optim_cfg.fine_tune_weight)
        hist.best_state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
        return hist


@contextlib.contextmanager
def torch_threads(threads: int) -> Iterator[None]:
    """torch's CPU thread count set to `threads` for the block (0: left as it is), the caller's restored after."""
    before = torch.get_num_threads()
    try:
        if threads:
            torch.set_num_threads(threads)
        yield
    finally:
        torch.set_num_threads(before)


@contextlib.contextmanager
def deterministic_mode(fill_uninitialized: bool = False) -> Iterator[None]:
    """Deterministic torch algorithms for the block, the caller's settings restored afterwards.

    fill_uninitialized: NaN-fill every new buffer (torch's default in deterministic mode). Off for
    training: every output buffer is written before it is read, and the filling cost a quarter of a step.
    """
    prev_det, prev_warn = (
        torch.are_deterministic_algorithms_enabled(),
        torch.is_deterministic_algorithms_warn_only_enabled(),
    )
    prev_fill = torch.utils.deterministic.fill_uninitialized_memory
    _set_deterministic(True, warn_only=True)
    torch.utils.deterministic.fill_uninitialized_memory = fill_uninitialized
    try:
        yield
    finally:
        _set_deterministic(prev_det, warn_only=prev_warn)
        torch.utils.deterministic.fill_uninitialized_memory = prev_fill


def _set_deterministic(mode: bool, warn_only: bool) -> None:
    """`torch.use_deterministic_algorithms` without its import of torch._inductor (1.4 s of every train
    process, docs/decisions.md #35): the flag is ATen's; inductor's copy matters only to torch.compile, so
    it is set where inductor is already loaded."""
    torch._C._set_deterministic_algorithms(mode, warn_only=warn_only)
    inductor_config = sys.modules.get("torch._inductor.config")
    if inductor_config is not None:
        inductor_config.deterministic = mode


#: samples the BatchNorm statistics are averaged over after training: a hundred clouds of ~900 points
#: (16k grouped points each in SA1) pin every channel's mean and variance; a full pass of a large training set
#: costs an epoch's forwards
RECALIBRATION_SAMPLES = 128


@torch.no_grad()
def recalibrate_batchnorm(
    model: nn.Module, batches: Iterable[Batch], device: str | torch.device = "cpu", max_samples: int | None = None
) -> int:
    """Replace every BatchNorm's running statistics by their exact average over `batches` (the first
    batches holding max_samples samples, when given).

    Train-mode forward passes without gradients, with momentum None (a cumulative average), so the
    eval-mode network normalises with the statistics its weights were trained with, whatever the
    number of steps. Weights are untouched; returns the number of batches seen (0: nothing changed).
    """
    norms = [m for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    saved = {
        m: (m.running_mean.clone(), m.running_var.clone(), m.num_batches_tracked.clone(), m.momentum) for m in norms
    }
    for m in norms:
        m.reset_running_stats()
        m.momentum = None
    model.train()
    seen = samples = 0
    for batch in batches:
        if max_samples is not None and samples >= max_samples:
            break
        b = batch.to(device)
        model.forward_raw(b.xyz, b.feats, b.indices, b.tactile)
        seen, samples = seen + 1, samples + b.size
    for m in norms:
        mean, var, count, momentum = saved[m]
        m.momentum = momentum
        if not seen:
            m.running_mean.copy_(mean), m.running_var.copy_(var), m.num_batches_tracked.copy_(count)
    model.eval()
    return seen


@torch.no_grad()
def predict_batches(
    model: nn.Module, batches: Iterable[Batch], device: str | torch.device = "cpu"
) -> tuple[np.ndarray, np.ndarray]:
    """Eval-mode predictions on every point: prob (F, N) and force (F, N, 3), numpy."""
    model.eval()
    dev = torch.device(device)
    probs, forces = [], []
    for batch in batches:
        b = batch.to(dev)
        p, f = model(b.xyz, b.feats, b.indices, b.tactile)
        probs.append(p.cpu().numpy())
        forces.append(f.cpu().numpy())
    return np.concatenate(probs), np.concatenate(forces)


def save_checkpoint(model: nn.Module, path: str | Path) -> None:
    """Weights only (a state_dict), loadable with weights_only=True."""
    torch.save(model.state_dict(), Path(path))


def load_checkpoint(path: str | Path, model: nn.Module | None = None) -> dict[str, torch.Tensor]:
    """The state_dict at path (CPU tensors), loaded into model when given."""
    state = torch.load(Path(path), map_location="cpu", weights_only=True)
    if model is not None:
        model.load_state_dict(state)
    return state
