"""Stage `train@<variant>`: the contact-field model, sim pre-training then real alignment (DESIGN 7)."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Iterator

import numpy as np
import torch

from learning.data import Augment, Batch, Sample, augment, iterate_batches, marker_history, with_indices
from learning.losses import LossConfig
from learning.pointnet2 import ContactFieldNet, NetConfig, count_parameters
from learning.samples import FrameInputs, build_sample
from learning.train import OptimConfig, load_checkpoint, save_checkpoint, train
from learning.variants import VARIANTS, Variant
from physics.environment import Environment
from physics.labels import place_points_per_frame
from physics.pads import PadModel
from pipeline.context import StageContext
from pipeline.store import Artifact
from schemas.dynamics import PAD_FIELDS
from schemas.params.train import StageSchedule

WEIGHTS = "weights.pt"


def _split(rng: np.random.Generator, n_episodes: int, val_fraction: float) -> np.ndarray:
    """Validation episodes: whole episodes, never frames of a training episode."""
    n_val = int(round(val_fraction * n_episodes)) if n_episodes > 1 else 0
    return np.sort(rng.permutation(n_episodes)[:n_val])


def _pick(rng: np.random.Generator, candidates: np.ndarray, n: int) -> np.ndarray:
    return np.sort(rng.permutation(candidates)[: min(n, len(candidates))])


def _frames(
    frames: np.ndarray, episode: np.ndarray, offsets: np.ndarray, points: np.ndarray, markers: np.ndarray,
    hand: np.ndarray, half_gap: np.ndarray, meshes: dict[int, tuple[np.ndarray, np.ndarray]], prob: np.ndarray,
    force: np.ndarray,
) -> list[FrameInputs]:
    out = []
    for k, f in enumerate(frames):
        e = int(episode[f])
        lo, hi = int(offsets[e]), int(offsets[e + 1])
        verts, faces = meshes[e]
        out.append(FrameInputs(points[k], verts, faces, PadModel.nominal(1.0, 1.0, float(half_gap[e])).marker_positions_world(hand[f]),
                               marker_history(markers[lo:hi], int(f - lo)), prob[k], force[k]))
    return out


def _mesh(env: Environment) -> tuple[np.ndarray, np.ndarray]:
    m = env.mesh()
    return np.asarray(m.vertices), np.asarray(m.faces)


def sim_frames(ctx: StageContext, n: int, rng: np.random.Generator) -> tuple[list[FrameInputs], list[FrameInputs]]:
    tools, dyn, tac = ctx.read("tools"), ctx.read("dynamics"), ctx.read("tactile")
    prob, force = ctx.read("label_prob"), ctx.read("label_force")
    episode, offsets = dyn.numpy("episode"), dyn.numpy("frame_offsets")
    val_eps = _split(rng, len(offsets) - 1, ctx.section.val_fraction)
    pads = dyn.numpy("pad")
    half_gap = pads[:, PAD_FIELDS.index("half_gap")]
    meshes = {e: _mesh(Environment.from_vector(v)) for e, v in enumerate(dyn.numpy("environment"))}
    return tuple(  # type: ignore[return-value]
        _frames(f, episode, offsets,
                place_points_per_frame(tools.numpy("points").astype(np.float64), dyn.numpy("tool")[f], dyn.numpy("tool_pose")[f]),
                tac.numpy("markers"), dyn.numpy("hand_pose"), half_gap, meshes,
                _rows(prob, "prob", f), _rows(force, "force", f))
        for f in _train_val(rng, episode, val_eps, np.ones(len(episode), dtype=bool), n)
    )


def real_frames(ctx: StageContext, n: int, rng: np.random.Generator) -> tuple[list[FrameInputs], list[FrameInputs]]:
    m, labels = ctx.read("measured"), ctx.read("real_labels")
    scale = ctx.read_json("calibration")["scale"]
    episode, offsets = m.numpy("episode"), m.numpy("frame_offsets")
    val_eps = _split(rng, len(offsets) - 1, ctx.section.val_fraction)
    table = m.numpy("table_z")
    meshes = {e: _mesh(Environment(table_z=float(table[lo]))) for e, (lo, _) in enumerate(zip(offsets[:-1], offsets[1:]))}
    markers = m.numpy("markers").astype(np.float64) * scale  # calibrated to the simulator's scale
    valid = labels.numpy("valid") == 1
    return tuple(  # type: ignore[return-value]
        _frames(f, episode, offsets,
                place_points_per_frame(m.numpy("tool_points").astype(np.float64), m.numpy("tool")[f], m.numpy("tool_pose")[f]),
                markers, m.numpy("hand_pose"), m.numpy("grasp_half_gap"), meshes,
                _rows(labels, "prob", f), _rows(labels, "force", f))
        for f in _train_val(rng, episode, val_eps, valid, n)
    )


def _rows(art: Artifact, name: str, frames: np.ndarray) -> np.ndarray:
    """Only the chosen frames, read chunk by chunk (never the whole array)."""
    return art.array(name).get_orthogonal_selection((frames,))


def _train_val(rng: np.random.Generator, episode: np.ndarray, val_eps: np.ndarray, usable: np.ndarray, n: int):
    is_val = np.isin(episode, val_eps)
    train_f = _pick(rng, np.flatnonzero(usable & ~is_val), n)
    val_f = _pick(rng, np.flatnonzero(usable & is_val), max(1, n // 4))
    return train_f, val_f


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
    frames: tuple[list[FrameInputs], list[FrameInputs]], sched: StageSchedule, device: str, init: dict | None,
) -> tuple[list[dict], dict]:
    p = ctx.section
    none = Augment.none()
    stage_seed = {"sim": 11, "real": 12}[name]
    rng = ctx.rng(stage_seed)
    compose = lambda fs: [build_sample(f, variant, rng, none, net, p.env_points, p.env_radius) for f in fs]  # noqa: E731
    base, val = compose(frames[0]), compose(frames[1])
    aug = Augment(sched.translation, sched.rotation_deg, p.jitter, p.tactile_noise)
    # epoch streams of the two stages never meet: sim epochs 1_000_000+, real epochs 2_000_000+
    loader = _loader(base, val, sched, aug, net, lambda epoch: ctx.rng(1_000_000 * (stage_seed - 10) + epoch))
    optim = OptimConfig(lr=sched.lr, weight_decay=p.weight_decay, plateau_patience=p.plateau_patience,
                        plateau_factor=p.plateau_factor)
    t0 = time.perf_counter()
    hist = train(model, loader, loss, optim, sched.epochs, device=device, seed=ctx.seed + stage_seed, init_state=init)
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
    init = None
    if variant.init_from:
        init = load_checkpoint(ctx.read_variant_dir("model", variant.init_from) / WEIGHTS)
        model.load_state_dict(init)
        summary["sim"] = {"from": variant.init_from}
    elif variant.sim_stage:
        c, summary["sim"] = _stage(ctx, "sim", model, variant, net, loss, sim_frames(ctx, p.sim.frames, ctx.rng(3)),
                                   p.sim, device, None)
        curves += c
    if variant.real_stage:
        state = {k: v.detach().clone() for k, v in model.state_dict().items()} if (variant.sim_stage or init) else None
        c, summary["real"] = _stage(ctx, "real", model, variant, net, loss, real_frames(ctx, p.real.frames, ctx.rng(4)),
                                    p.real, device, state)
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
