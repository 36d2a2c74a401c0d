"""One stage of the contact-field model's training (sim pre-training or real alignment) and the calibration after it.

What stages/train.py runs between reading the frames and writing the model directory: a stage's samples are
composed and indexed once, every epoch then draws fresh augmentations of them (rigid motions keep the indices,
learning/clouds.py) under the stage's schedule and torch seed (`fit_stage`); the calibration frames, held out of the
fitting, then give the force gain folded into the force head and the decision threshold, folded into the probability
head as a logit offset unless train.fold_threshold is off (`calibrate`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterator

import numpy as np
import torch

from learning.clouds import Augment, Batch, Sample, augment, iterate_batches
from learning.force_gain import median_gain, scale_force_head
from learning.losses import LossConfig, optimal_constant
from learning.metrics import THRESHOLD
from learning.pointnet2 import ContactFieldNet, NetConfig
from learning.samples import FrameInputs, build_samples
from learning.threshold import best_f1_threshold
from learning.train import LogFn, OptimConfig, predict_batches, train
from learning.variants import Variant
from schemas.params.train import StageSchedule, TrainParams

#: each training stage's torch seed is the global seed plus this (chosen with the train stage's random streams)
TORCH_SEED_OFFSET = {"sim": 11, "real": 12}
#: train.seed (or train.data_seed) s moves a stage's epoch streams by s x this (more than any stage's epochs,
#: fewer than the gap between the sim and real epoch streams for every allowed s)
EPOCH_SPAN = 10_000


def torch_seed(base: int, train_seed: int) -> int:
    """The torch seed of a draw at `base` (the pipeline seed plus an offset); at train.seed 0 that seed itself,
    so the default run keeps its bytes, else one derived from both seeds."""
    return base if train_seed == 0 else int(np.random.SeedSequence([base, train_seed]).generate_state(1)[0])


#: the spawn key of ensemble members' seeds: a domain of their own, so member m of train.seed 0 never draws
#: train.seed m's seeds (torch_seed derives those from the same two numbers, without a key)
MEMBER_KEY = 0x6D656D62


def member_seed(seed: int, member: int) -> int:
    """An ensemble member's torch seed: member 0 the seed itself (a one-network model keeps its bytes), another
    one derived from both in the members' own domain."""
    if member == 0:
        return seed
    return int(np.random.SeedSequence(seed, spawn_key=(MEMBER_KEY, member)).generate_state(1)[0])


def member_stream(rng: np.random.Generator, member: int) -> np.random.Generator:
    """An ensemble member's item of a random stream: member 0 the item itself, another a generator seeded by the
    item's first draw and the member (its augmentations and batch order its own)."""
    return rng if member == 0 else np.random.default_rng([int(rng.integers(2**63)), member])


def epoch_index(p: TrainParams, epoch: int) -> int:
    """The item of a stage's epoch stream (augmentations, batch order) that draws `epoch`: moved by train.data_seed,
    or by train.seed where no data seed is given."""
    return epoch + (p.seed if p.data_seed is None else p.data_seed) * EPOCH_SPAN


@dataclasses.dataclass(frozen=True)
class Schedule:
    """One stage's optimisation: the params' schedule, with the from-scratch lr/epochs where it applies."""

    sched: StageSchedule
    lr: float
    epochs: int
    fine_tune_weight: float = 1.0  # < 1: the saved weights lean back towards the pre-trained ones (WiSE-FT)


def real_schedule(p: TrainParams, pretrained: bool) -> Schedule:
    """The real stage's schedule: fine-tuning a pre-trained model, or from scratch with the sim stage's warm-up,
    weight averaging, lr and epochs (unless train.scratch_lr / scratch_epochs say otherwise)."""
    if pretrained:
        return Schedule(p.real, p.real.lr, p.real.epochs, p.fine_tune_weight)
    scratch = p.real.model_copy(update={"warmup_steps": p.sim.warmup_steps, "average": p.sim.average})
    return Schedule(scratch, p.scratch_lr or p.sim.lr, p.sim.epochs if p.scratch_epochs is None else p.scratch_epochs)


def _loader(
    base: list[Sample], sched: StageSchedule, aug: Augment, seed_rng: Callable[[int], np.random.Generator]
) -> Callable[[str, int], Iterator[Batch]]:
    """Fresh augmentations of the indexed samples every epoch; no validation split (test episodes stay
    unseen, and the best epoch is the lowest training loss)."""

    def load(split: str, epoch: int) -> Iterator[Batch]:
        if split == "val":
            return iter(())
        rng = seed_rng(epoch)
        return iterate_batches([augment(s, aug, rng) for s in base], sched.batch, rng)

    return load


def fit_stage(
    name: str,
    model: ContactFieldNet,
    variant: Variant,
    net: NetConfig,
    loss: LossConfig,
    frames: list[FrameInputs],
    plan: Schedule,
    device: str,
    p: TrainParams,
    seed: int,
    samples_rng: np.random.Generator,
    epoch_rng: Callable[[int], np.random.Generator],
    log_fn: LogFn | None = None,
    member: int = 0,
) -> tuple[list[dict], dict]:
    """(curves, summary) of training `model` in place on the frames: stage `name` ("sim" or "real") of the run of
    pipeline seed `seed`, as ensemble member `member`. samples_rng composes the samples (every member's the same);
    epoch_rng(i) is item i of the stage's epoch stream."""
    sched = plan.sched
    base = build_samples(
        frames, variant, samples_rng, Augment.none(), net, p.env_points, p.env_radius, p.tactile_reference
    )
    aug = Augment(sched.translation, sched.rotation_deg, p.jitter, p.tactile_noise)
    loader = _loader(base, sched, aug, lambda epoch: member_stream(epoch_rng(epoch_index(p, epoch)), member))
    optim = OptimConfig(
        lr=plan.lr,
        weight_decay=p.weight_decay,
        plateau_patience=p.plateau_patience,
        plateau_factor=p.plateau_factor,
        warmup_steps=sched.warmup_steps,
        average_from=_average_from(sched, plan.epochs, len(base)),
        fine_tune_weight=plan.fine_tune_weight,
    )
    t0 = time.perf_counter()
    hist = train(
        model,
        loader,
        loss,
        optim,
        plan.epochs,
        device=device,
        seed=member_seed(torch_seed(seed + TORCH_SEED_OFFSET[name], p.seed), member),
        log_fn=log_fn,
    )
    seconds = time.perf_counter() - t0
    curves = [
        {"stage": name, "epoch": i, "train_loss": tr, "val_loss": None if np.isnan(va) else va, "lr": lr}
        for i, (tr, va, lr) in enumerate(zip(hist.train_loss, hist.val_loss, hist.lr, strict=True))
    ]
    summary = {
        "train_frames": len(base),
        "val_frames": 0,
        "epochs": plan.epochs,
        "lr": plan.lr,
        "best_epoch": hist.best_epoch,
        "best_loss": hist.best_loss,
        "seconds": seconds,
    }
    return curves, summary


def _average_from(sched: StageSchedule, epochs: int, frames: int) -> int | None:
    """The first averaged optimizer step of a stage (None: no averaging)."""
    steps = epochs * -(-frames // sched.batch)
    return None if sched.average <= 0.0 or steps == 0 else steps - max(1, round(sched.average * steps))


def start_at_prior(model: ContactFieldNet, net: NetConfig, loss: LossConfig, frames: list[FrameInputs]) -> NetConfig:
    """A from-scratch model's probability head set to the loss's optimal constant on these frames'
    labels (docs/decisions.md #31); the returned config records it."""
    labels = [f.prob for f in frames if f.prob is not None]
    if not labels or not loss.use_prob:
        return net
    prior = optimal_constant(np.stack(labels), loss)
    model.set_prior(prior)
    return dataclasses.replace(net, prob_prior=prior)


@dataclasses.dataclass(frozen=True)
class Calibration:
    """What a stage's calibration frames gave: the threshold the saved model's probabilities are cut at (0.5 once
    the chosen one is folded in; None without a probability head), the max-F1 threshold chosen on those frames
    (None: no probability head), and the force gain folded into the force head."""

    threshold: float | None
    chosen: float | None
    gain: float


@torch.no_grad()
def fold_threshold(model: ContactFieldNet, threshold: float) -> None:
    """Shift the probability head's last bias by -logit(threshold): sigmoid(z) >= threshold becomes
    sigmoid(z') >= 0.5, every prediction's order kept (the head's output is a logit)."""
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"a decision threshold must lie in (0, 1), got {threshold}")
    model.prob_head.out.bias.sub_(math.log(threshold / (1.0 - threshold)))


def calibrate(
    model: ContactFieldNet,
    variant: Variant,
    net: NetConfig,
    frames: list[FrameInputs],
    groups: np.ndarray,
    batch: int,
    device: str,
    p: TrainParams,
    rng: np.random.Generator,
    previous: float | None = None,
) -> Calibration:
    """The calibration on these frames, the gain (and, under train.fold_threshold, the threshold) folded into
    the model.

    The threshold is the max-F1 one; the gain the median over `groups` (the held-out tools or episodes, one per
    frame) of their least-squares scales of the predicted forces (learning/force_gain.py). Without frames nothing
    changes: gain 1 and the `previous` stage's threshold. rng draws the frames' environment points."""
    if not frames:
        return Calibration(previous, None, 1.0)
    samples = build_samples(frames, variant, rng, Augment.none(), net, p.env_points, p.env_radius, p.tactile_reference)
    prob, force = predict_batches(model, iterate_batches(samples, batch), device)
    t = net.n_tool
    gain = median_gain(force[:, :t], np.stack([s.force for s in samples]), groups)
    scale_force_head(model, gain)
    if not variant.use_prob:
        return Calibration(None, None, gain)
    chosen = best_f1_threshold(prob[:, :t], np.stack([s.prob for s in samples]))
    if not p.fold_threshold:
        return Calibration(chosen, chosen, gain)
    fold_threshold(model, chosen)
    return Calibration(THRESHOLD, chosen, gain)
