"""Stage `train@<variant>`: the contact-field model, sim pre-training then real alignment (docs/architecture.md).

Samples are composed and indexed once per stage; every epoch then draws fresh augmentations of them
(rigid motions keep the indices, learning/data.py). What is saved is what `evaluate` scores: the best
epoch's weights (or their average over the last steps) with recalibrated BatchNorm statistics (for a
pre-trained model's real stage, interpolated back towards the pre-trained weights by
`train.fine_tune_weight`), the force gain folded into the force head, and the decision threshold, both
chosen on the calibration episodes of each stage, held out of its fitting (`threshold` and `force_gain`
in config.json).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from collections.abc import Callable, Iterator

import numpy as np
import torch

from learning.data import Augment, Batch, GeometryAugment, Sample, augment, iterate_batches
from learning.losses import LossConfig, optimal_constant
from learning.pointnet2 import ContactFieldNet, NetConfig, count_parameters
from learning.samples import FrameInputs, build_samples, perturb_frames, reference_of
from learning.splits import calibration_split
from learning.force_gain import median_gain, scale_force_head
from learning.threshold import best_f1_threshold
from learning.train import OptimConfig, load_checkpoint, predict, save_checkpoint, torch_threads, train
from learning.variants import VARIANTS, Variant
from pipeline.context import StageContext
from pipeline.runtime import progress_bar
from schemas.params.train import StageSchedule
from stages.datasets import Source, pick, real_source, sim_source, splits
from schemas.params import TrainParams

WEIGHTS = "weights.pt"


#: frames of the calibration episodes the threshold is chosen on (inference only: cheap beside training)
CALIBRATION_FRAMES = 128
#: the stage's random streams (ctx.rng(name, i): item index + i of the stage's generators; the indices are the
#: ones these draws always had, so the weights stay byte-identical): sim epochs 1_000_000+, real 2_000_000+
RNG_STREAMS = {"sim-fit": 3, "real-fit": 4, "sim-calibration": 5, "real-calibration": 6, "sim-samples": 11,
               "real-samples": 12, "sim-threshold": 13, "real-threshold": 14, "rehearsal": 15,
               "sim-calibration-split": 16, "real-calibration-split": 17, "sim-geometry": 18, "sim-epoch": 1_000_000, "real-epoch": 2_000_000}
#: each training stage's torch seed is the global seed plus this (chosen with the streams above)
TORCH_SEED_OFFSET = {"sim": 11, "real": 12}
#: train.seed s moves a stage's epoch streams by s x this (more than any stage's epochs, fewer than the gap
#: between the sim and real epoch streams for every allowed s)
EPOCH_SPAN = 10_000


def _torch_seed(ctx: StageContext, base: int) -> int:
    """The torch seed of a draw at `base` (the pipeline seed plus an offset); at train.seed 0 that seed itself,
    so the default run keeps its bytes, else one derived from both seeds."""
    s = ctx.section_as(TrainParams).seed
    return base if s == 0 else int(np.random.SeedSequence([base, s]).generate_state(1)[0])


@dataclasses.dataclass(frozen=True)
class _Side:
    """The training frames of one side: up to `frames` of the fitted training episodes (the split every
    variant shares) and up to CALIBRATION_FRAMES of the held-out calibration episodes
    (learning/splits.py) that the decision threshold is chosen on; without calibration episodes, the
    fitted frames are all there is."""

    source: Source
    fit: np.ndarray
    calibration: np.ndarray

    @property
    def calibration_groups(self) -> np.ndarray:
        """The held-out group of every calibration frame: its tool (sim) or its episode (real), as split."""
        episodes = self.source.episode[self.calibration]
        return self.source.episode_tool[episodes] if self.source.kind == "sim" else episodes


def _side(ctx: StageContext, kind: str, n: int) -> _Side:
    source = sim_source(ctx) if kind == "sim" else real_source(ctx)
    train = splits(ctx, source)["train"]
    # sim holds out tools of every category, real holds out episodes (of the one real training category)
    groups, strata = (source.episode_tool[train], source.episode_category[train]) if kind == "sim" else (train, None)
    fit_eps, cal_eps = calibration_split(train, groups, ctx.rng(f"{kind}-calibration-split"), strata=strata)
    fit = pick(ctx.rng(f"{kind}-fit"), source.frames_of(fit_eps), n)
    candidates = source.frames_of(cal_eps)
    calibration = pick(ctx.rng(f"{kind}-calibration"), candidates, CALIBRATION_FRAMES) if len(candidates) else fit
    return _Side(source, fit, calibration)


def _rehearsal(ctx: StageContext, sim: _Side, n: int) -> list[FrameInputs]:
    """Up to n of the sim stage's own training frames, replayed in the real stage beside the real ones.

    The real set holds one category (scrapers); fine-tuned on it alone, a small model forgets what the sim
    stage taught it of the others (crayons) within a few dozen steps. Drawn from the frames the sim stage
    fitted, so the real stage sees no sim frame the sim stage did not.
    """
    return sim.source.inputs(pick(ctx.rng("rehearsal"), sim.fit, n))


def _loader(base: list[Sample], sched: StageSchedule, aug: Augment,
            seed_rng: Callable[[int], np.random.Generator]) -> Callable[[str, int], Iterator[Batch]]:
    """Fresh augmentations of the indexed samples every epoch; no validation split (test episodes stay
    unseen, and the best epoch is the lowest training loss)."""

    def load(split: str, epoch: int) -> Iterator[Batch]:
        if split == "val":
            return iter(())
        rng = seed_rng(epoch)
        return iterate_batches([augment(s, aug, rng) for s in base], sched.batch, rng)

    return load


@dataclasses.dataclass(frozen=True)
class _Schedule:
    """One stage's optimisation: the params' schedule, with the from-scratch lr/epochs where it applies."""

    sched: StageSchedule
    lr: float
    epochs: int
    fine_tune_weight: float = 1.0  # < 1: the saved weights lean back towards the pre-trained ones (WiSE-FT)


def _stage(
    ctx: StageContext, name: str, model: ContactFieldNet, variant: Variant, net: NetConfig, loss: LossConfig,
    frames: list[FrameInputs], plan: _Schedule, device: str,
) -> tuple[list[dict], dict]:
    p, sched = ctx.section_as(TrainParams), plan.sched
    base = build_samples(frames, variant, ctx.rng(f"{name}-samples"), Augment.none(), net, p.env_points, p.env_radius,
                         p.tactile_reference)
    aug = Augment(sched.translation, sched.rotation_deg, p.jitter, p.tactile_noise)
    loader = _loader(base, sched, aug, lambda epoch: ctx.rng(f"{name}-epoch", epoch + p.seed * EPOCH_SPAN))
    optim = OptimConfig(lr=plan.lr, weight_decay=p.weight_decay, plateau_patience=p.plateau_patience,
                        plateau_factor=p.plateau_factor, warmup_steps=sched.warmup_steps,
                        average_from=_average_from(sched, plan.epochs, len(base)), fine_tune_weight=plan.fine_tune_weight)
    t0 = time.perf_counter()
    with progress_bar() as bar:
        task = bar.add_task(f"{ctx.stage.run_name} {name}", total=plan.epochs)
        hist = train(model, loader, loss, optim, plan.epochs, device=device, seed=_torch_seed(ctx, ctx.seed + TORCH_SEED_OFFSET[name]),
                     log_fn=lambda _: bar.advance(task))
    seconds = time.perf_counter() - t0
    curves = [
        {"stage": name, "epoch": i, "train_loss": tr, "val_loss": None if np.isnan(va) else va, "lr": lr}
        for i, (tr, va, lr) in enumerate(zip(hist.train_loss, hist.val_loss, hist.lr, strict=True))
    ]
    summary = {"train_frames": len(base), "val_frames": 0, "epochs": plan.epochs, "lr": plan.lr,
               "best_epoch": hist.best_epoch, "best_loss": hist.best_loss, "seconds": seconds}
    return curves, summary


def _average_from(sched: StageSchedule, epochs: int, frames: int) -> int | None:
    """The first averaged optimizer step of a stage (None: no averaging)."""
    steps = epochs * -(-frames // sched.batch)
    return None if sched.average <= 0.0 or steps == 0 else steps - max(1, round(sched.average * steps))


def _start_at_prior(model: ContactFieldNet, net: NetConfig, loss: LossConfig,
                    frames: list[FrameInputs]) -> NetConfig:
    """A from-scratch model's probability head set to the loss's optimal constant on these frames'
    labels (docs/decisions.md #31); the returned config records it."""
    labels = [f.prob for f in frames if f.prob is not None]
    if not labels or not loss.use_prob:
        return net
    prior = optimal_constant(np.stack(labels), loss)
    model.set_prior(prior)
    return dataclasses.replace(net, prob_prior=prior)


def _calibrate(ctx: StageContext, name: str, model: ContactFieldNet, variant: Variant, net: NetConfig,
               frames: list[FrameInputs], groups: np.ndarray, batch: int, device: str) -> tuple[float | None, float]:
    """(decision threshold, force gain) on the calibration frames, the gain folded into the model.

    The threshold is the max-F1 one (None without a probability head); the gain the median over `groups`
    (the held-out tools or episodes, one per frame) of their least-squares scales of the predicted forces
    (learning/force_gain.py; 1 without frames)."""
    if not frames:
        return None, 1.0
    p = ctx.section_as(TrainParams)
    samples = build_samples(frames, variant, ctx.rng(f"{name}-threshold"), Augment.none(), net,
                            p.env_points, p.env_radius, p.tactile_reference)
    prob, force = predict(model, iterate_batches(samples, batch), device)
    t = net.n_tool
    gain = median_gain(force[:, :t], np.stack([s.force for s in samples]), groups)  # type: ignore[misc]
    scale_force_head(model, gain)
    if not variant.use_prob:
        return None, gain
    return best_f1_threshold(prob[:, :t], np.stack([s.prob for s in samples])), gain  # type: ignore[misc]


def run(ctx: StageContext) -> None:
    p = ctx.section_as(TrainParams)
    variant = VARIANTS[ctx.stage.variant or ""]
    device = ctx.options.get("device") or p.device
    if device == "cuda" and not torch.cuda.is_available():
        from pipeline.errors import UserError

        raise UserError("train: --device cuda requested, but torch sees no CUDA device")
    with torch_threads(p.threads):
        _train_variant(ctx, variant, device)


def _train_variant(ctx: StageContext, variant: Variant, device: str) -> None:
    p = ctx.section_as(TrainParams)
    torch.manual_seed(_torch_seed(ctx, ctx.seed))  # the initial weights
    net = variant.net_config(NetConfig())
    loss = variant.loss_config(LossConfig(force_unit=p.force_unit))
    model = ContactFieldNet(net)
    curves: list[dict] = []
    summary: dict = {}
    threshold: float | None = None
    gains: dict[str, float] = {}  # force gain folded in after each stage (learning/force_gain.py)
    # each side's source is read once per run, whichever of the sim stage and the rehearsal needs it
    sides = functools.cache(lambda kind: _side(ctx, kind, getattr(p, kind).frames))
    if variant.init_from:  # the model carries these weights into its real stage
        source = ctx.read_variant_dir("model", variant.init_from)
        model.load_state_dict(load_checkpoint(source / WEIGHTS))
        prior = json.loads((source / "config.json").read_text())
        threshold = prior.get("threshold")
        if reference_of(prior) != p.tactile_reference:  # the weights read the marker fields one way only
            from pipeline.errors import UserError

            raise UserError(f"train@{variant.name}: train.tactile_reference is {p.tactile_reference!r}, but "
                            f"models/{variant.init_from} was trained with {reference_of(prior)!r}; retrain it")
        summary["sim"] = {"from": variant.init_from}
    elif variant.sim_stage:
        sim = sides("sim")
        # geometric domain randomisation (off by default): once per sample, before the indices are computed
        frames = perturb_frames(sim.source.inputs(sim.fit), GeometryAugment(**p.geometry.model_dump()),
                                ctx.rng("sim-geometry"))
        net = _start_at_prior(model, net, loss, frames)
        c, summary["sim"] = _stage(ctx, "sim", model, variant, net, loss, frames,
                                   _Schedule(p.sim, p.sim.lr, p.sim.epochs), device)
        curves += c
        threshold, gains["sim"] = _calibrate(ctx, "sim", model, variant, net, sim.source.inputs(sim.calibration),
                                             sim.calibration_groups, p.sim.batch, device)
    if variant.real_stage:
        pretrained = variant.sim_stage or variant.init_from is not None
        # from scratch: the sim stage's warm-up and weight averaging
        scratch = p.real.model_copy(update={"warmup_steps": p.sim.warmup_steps, "average": p.sim.average})
        plan = (_Schedule(p.real, p.real.lr, p.real.epochs, p.fine_tune_weight) if pretrained else
                _Schedule(scratch, p.scratch_lr or p.sim.lr, p.sim.epochs if p.scratch_epochs is None else p.scratch_epochs))
        real = sides("real")
        rehearsal = _rehearsal(ctx, sides("sim"), p.rehearsal_frames) if pretrained and p.rehearsal_frames else []
        frames = real.source.inputs(real.fit) + rehearsal
        if not pretrained:
            net = _start_at_prior(model, net, loss, frames)
        c, summary["real"] = _stage(ctx, "real", model, variant, net, loss, frames, plan, device)
        summary["real"]["rehearsal_frames"] = len(rehearsal)
        curves += [{**r, "epoch": r["epoch"] + (p.sim.epochs if variant.sim_stage else 0)} for r in c]
        threshold, gains["real"] = _calibrate(ctx, "real", model, variant, net, real.source.inputs(real.calibration),
                                              real.calibration_groups, p.real.batch, device)
    out = ctx.output_dir("model")
    save_checkpoint(model.cpu(), out / WEIGHTS)
    config = {
        "variant": dataclasses.asdict(variant),
        "net": dataclasses.asdict(net),
        "loss": dataclasses.asdict(loss),
        "parameters": count_parameters(model),
        "device": device,
        "threshold": threshold,
        "force_gain": gains,
        # how the model's input clouds are built around the tool, so a model directory alone can be run (scf predict)
        "cloud": {"env_points": p.env_points, "env_radius": p.env_radius, "tactile_reference": p.tactile_reference},
        "summary": {k: {kk: vv for kk, vv in v.items() if kk != "seconds"} for k, v in summary.items()},
    }
    (out / "config.json").write_text(json.dumps(config, indent=2, sort_keys=True, default=str) + "\n")
    ctx.write_json("curves", {"variant": variant.name, "curves": curves})
    for k, v in summary.items():  # wall time goes to the console, never into an artifact (bytes must repeat)
        if "seconds" in v:
            print(f"{ctx.stage.run_name}: {k} stage {v['train_frames']} frames x {v['epochs']} epochs in {v['seconds']:.1f} s")
