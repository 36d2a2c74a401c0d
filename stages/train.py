"""Stage `train@<variant>`: the contact-field model, sim pre-training then real alignment (DESIGN 7)."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Iterator

import numpy as np
import torch

from learning.data import Augment, Batch, Sample, augment, iterate_batches, with_indices
from learning.losses import LossConfig
from learning.pointnet2 import ContactFieldNet, NetConfig, count_parameters
from learning.samples import FrameInputs, build_sample
from learning.train import OptimConfig, load_checkpoint, save_checkpoint, train
from learning.variants import VARIANTS, Variant
from pipeline.context import StageContext
from schemas.params.train import StageSchedule
from stages.datasets import pick, real_source, sim_source, splits

WEIGHTS = "weights.pt"


def training_frames(ctx: StageContext, kind: str, n: int) -> list[FrameInputs]:
    """Up to n frames of the training episodes of one side (the split every variant shares)."""
    source = sim_source(ctx) if kind == "sim" else real_source(ctx)
    return source.inputs(pick(ctx.rng({"sim": 3, "real": 4}[kind]), source.frames_of(splits(ctx, source)["train"]), n))


def _loader(base: list[Sample], val: list[Sample], sched: StageSchedule, aug: Augment, net: NetConfig,
            seed_rng: Callable[[int], np.random.Generator]) -> Callable[[str, int], Iterator[Batch]]:
    """Fresh augmentations every epoch for training; validation samples stay fixed."""
    val_indexed = [with_indices(s, net) for s in val]

    def load(split: str, epoch: int) -> Iterator[Batch]:
        if split == "val":
            return iterate_batches(val_indexed, sched.batch) if val_indexed else iter(())
        rng = seed_rng(epoch)
        samples = [with_indices(augment(s, aug, rng), net) for s in base]
        return iterate_batches(samples, sched.batch, rng)

    return load


def _stage(
    ctx: StageContext, name: str, model: ContactFieldNet, variant: Variant, net: NetConfig, loss: LossConfig,
    frames: list[FrameInputs], sched: StageSchedule, device: str,
) -> tuple[list[dict], dict]:
    p = ctx.section
    none = Augment.none()
    stage_seed = {"sim": 11, "real": 12}[name]
    rng = ctx.rng(stage_seed)
    compose = lambda fs: [build_sample(f, variant, rng, none, net, p.env_points, p.env_radius) for f in fs]  # noqa: E731
    # no validation split: test episodes stay unseen, and the best epoch is the lowest training loss
    base, val = compose(frames), []
    aug = Augment(sched.translation, sched.rotation_deg, p.jitter, p.tactile_noise)
    # epoch streams of the two stages never meet: sim epochs 1_000_000+, real epochs 2_000_000+
    loader = _loader(base, val, sched, aug, net, lambda epoch: ctx.rng(1_000_000 * (stage_seed - 10) + epoch))
    optim = OptimConfig(lr=sched.lr, weight_decay=p.weight_decay, plateau_patience=p.plateau_patience,
                        plateau_factor=p.plateau_factor)
    t0 = time.perf_counter()
    hist = train(model, loader, loss, optim, sched.epochs, device=device, seed=ctx.seed + stage_seed)
    seconds = time.perf_counter() - t0
    if hist.best_state is not None:
        model.load_state_dict(hist.best_state)
    curves = [
        {"stage": name, "epoch": i, "train_loss": tr, "val_loss": None if np.isnan(va) else va, "lr": lr}
        for i, (tr, va, lr) in enumerate(zip(hist.train_loss, hist.val_loss, hist.lr, strict=True))
    ]
    summary = {"train_frames": len(base), "val_frames": len(val), "epochs": sched.epochs, "best_epoch": hist.best_epoch,
               "best_loss": hist.best_loss, "seconds": seconds}
    return curves, summary


def run(ctx: StageContext) -> None:
    p = ctx.section
    variant = VARIANTS[ctx.stage.variant or ""]
    device = ctx.options.get("device") or p.device
    if device == "cuda" and not torch.cuda.is_available():
        from pipeline.errors import UserError

        raise UserError("train: --device cuda requested, but torch sees no CUDA device")
    threads = torch.get_num_threads()
    try:
        if p.threads:
            torch.set_num_threads(p.threads)
        _train_variant(ctx, variant, device)
    finally:
        torch.set_num_threads(threads)


def _train_variant(ctx: StageContext, variant: Variant, device: str) -> None:
    p = ctx.section
    torch.manual_seed(ctx.seed)
    net = variant.net_config(NetConfig())
    loss = variant.loss_config(LossConfig())
    model = ContactFieldNet(net)
    curves: list[dict] = []
    summary: dict = {}
    if variant.init_from:  # the model carries these weights into its real stage
        model.load_state_dict(load_checkpoint(ctx.read_variant_dir("model", variant.init_from) / WEIGHTS))
        summary["sim"] = {"from": variant.init_from}
    elif variant.sim_stage:
        c, summary["sim"] = _stage(ctx, "sim", model, variant, net, loss, training_frames(ctx, "sim", p.sim.frames),
                                   p.sim, device)
        curves += c
    if variant.real_stage:
        c, summary["real"] = _stage(ctx, "real", model, variant, net, loss, training_frames(ctx, "real", p.real.frames),
                                    p.real, device)
        curves += [{**r, "epoch": r["epoch"] + (p.sim.epochs if variant.sim_stage else 0)} for r in c]
    out = ctx.output_dir("model")
    save_checkpoint(model.cpu(), out / WEIGHTS)
    config = {
        "variant": dataclasses.asdict(variant),
        "net": dataclasses.asdict(net),
        "loss": dataclasses.asdict(loss),
        "parameters": count_parameters(model),
        "device": device,
        "summary": {k: {kk: vv for kk, vv in v.items() if kk != "seconds"} for k, v in summary.items()},
    }
    (out / "config.json").write_text(json.dumps(config, indent=2, sort_keys=True, default=str) + "\n")
    ctx.write_json("curves", {"variant": variant.name, "curves": curves})
    for k, v in summary.items():  # wall time goes to the console, never into an artifact (bytes must repeat)
        if "seconds" in v:
            print(f"{ctx.stage.run_name}: {k} stage {v['train_frames']} frames x {v['epochs']} epochs in {v['seconds']:.1f} s")
