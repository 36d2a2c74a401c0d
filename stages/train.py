"""Stage `train@<variant>`: the contact-field model, sim pre-training then real alignment (docs/architecture.md).

Samples are composed and indexed once per stage; every epoch then draws fresh augmentations of them
(rigid motions keep the indices, learning/clouds.py; a stage's fitting is learning/fit.py). What is saved is what
`evaluate` scores: the best epoch's weights (or their average over the last steps) with recalibrated BatchNorm
statistics (for a pre-trained model's real stage, interpolated back towards the pre-trained weights by
`train.fine_tune_weight`), the force gain folded into the force head, and the decision threshold folded into the
probability head (so c >= 0.5 is the calibrated decision; `train.fold_threshold`), both chosen on the calibration
episodes of each stage, held out of its fitting (`threshold`, `force_gain` and each stage's `chosen_threshold` in
config.json, learning/model_dir.py).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import torch

from learning.clouds import GeometryAugment
from learning.ensemble import ContactFieldEnsemble, member_states
from learning.fit import Schedule, calibrate, fit_stage, member_seed, real_schedule, start_at_prior, torch_seed
from learning.losses import LossConfig
from learning.model_dir import Cloud, ModelConfig, ModelDirError, load_weights, summary_key
from learning.pointnet2 import ContactFieldNet, NetConfig, count_parameters
from learning.samples import FrameInputs, perturb_frames
from learning.splits import calibration_split
from learning.train import torch_threads
from learning.variants import VARIANTS
from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.runtime import progress_bar
from schemas.params import Params, TrainParams
from stages.datasets import SIM_INPUTS, Source, draw_frames, marker_calibration, real_source, sim_source, splits

#: frames of the calibration episodes the threshold is chosen on (inference only: cheap beside training)
CALIBRATION_FRAMES = 128
#: the stage's random streams (ctx.rng(name, i): item index + i of the stage's generators; the indices are the
#: ones these draws always had, so the weights stay byte-identical): sim epochs 1_000_000+, real 2_000_000+
RNG_STREAMS = {
    "sim-fit": 3,
    "real-fit": 4,
    "sim-calibration": 5,
    "real-calibration": 6,
    "sim-samples": 11,
    "real-samples": 12,
    "sim-threshold": 13,
    "real-threshold": 14,
    "rehearsal": 15,
    "sim-calibration-split": 16,
    "real-calibration-split": 17,
    "sim-geometry": 18,
    "sim-epoch": 1_000_000,
    "real-epoch": 2_000_000,
}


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


@dataclasses.dataclass(frozen=True)
class _Member:
    """One trained network of a model (an ensemble's member, or the model itself)."""

    network: ContactFieldNet
    net: NetConfig
    loss: LossConfig
    curves: list[dict]
    threshold: float | None
    gains: dict[str, float]


def _side(
    source: Source,
    params: Params,
    n: int,
    split_rng: np.random.Generator,
    fit_rng: np.random.Generator,
    calibration_rng: np.random.Generator,
) -> _Side:
    train = splits(source, params)["train"]
    # sim holds out tools of every category, real holds out episodes (of the one real training category)
    sim = source.kind == "sim"
    groups, strata = (source.episode_tool[train], source.episode_category[train]) if sim else (train, None)
    fit_eps, cal_eps = calibration_split(train, groups, split_rng, strata=strata)
    fit = draw_frames(fit_rng, source.frames_of(fit_eps), n)
    candidates = source.frames_of(cal_eps)
    calibration = draw_frames(calibration_rng, candidates, CALIBRATION_FRAMES) if len(candidates) else fit
    return _Side(source, fit, calibration)


def _rehearsal(sim: _Side, n: int, rng: np.random.Generator) -> list[FrameInputs]:
    """Up to n of the sim stage's own training frames, replayed in the real stage beside the real ones.

    The real set holds one category (scrapers); fine-tuned on it alone, a small model forgets what the sim
    stage taught it of the others (crayons) within a few dozen steps. Drawn from the frames the sim stage
    fitted, so the real stage sees no sim frame the sim stage did not.
    """
    return sim.source.inputs(draw_frames(rng, sim.fit, n))


def _prior(model_dir: Path, variant: str, init_from: str, p: TrainParams) -> ModelConfig:
    """The config of the model a variant starts from, trained with the params' tactile reference (the weights read
    the marker fields one way only)."""
    try:
        prior = ModelConfig.read(model_dir)
    except ModelDirError as exc:
        raise UserError(f"train@{variant}: models/{init_from}: {exc}") from None
    if prior.tactile_reference != p.tactile_reference:
        raise UserError(
            f"train@{variant}: train.tactile_reference is {p.tactile_reference!r}, but "
            f"models/{init_from} was trained with {prior.tactile_reference!r}; retrain it"
        )
    return prior


def run(ctx: StageContext) -> None:
    p = ctx.section_as(TrainParams)
    variant = VARIANTS[ctx.stage.variant or ""]
    device = ctx.options.get("device") or p.device
    if device == "cuda" and not torch.cuda.is_available():
        raise UserError("train: --device cuda requested, but torch sees no CUDA device")

    summary: dict = {}  # per stage, and what each side's source left out of its splits (config.json)
    markers = marker_calibration(ctx.read_json("calibration"), p)  # the rig's markers as this model sees them

    # each side's source is read once per run, whichever of the sim stage and the rehearsal needs it
    @functools.cache
    def sides(kind: str) -> _Side:
        source = (
            sim_source(*map(ctx.read, SIM_INPUTS))
            if kind == "sim"
            else real_source(ctx.read("measured"), ctx.read("real_labels"), markers)
        )
        draws = (ctx.rng(f"{kind}-{d}") for d in ("calibration-split", "fit", "calibration"))
        if (left_out := source.left_out()) is not None:  # implausible sim episodes: in no split (stages/datasets.py)
            ctx.note(f"{kind}_left_out", left_out)
            summary[f"{kind}_left_out"] = left_out
        return _side(source, ctx.params, getattr(p, kind).frames, *draws)

    def fit(
        name: str,
        model: ContactFieldNet,
        net: NetConfig,
        loss: LossConfig,
        frames: list[FrameInputs],
        plan: Schedule,
        member: int,
    ) -> tuple[list[dict], dict]:
        with progress_bar() as bar:
            label = ctx.stage.run_name + (f" member {member + 1}/{p.members}" if p.members > 1 else "")
            task = bar.add_task(f"{label} {name}", total=plan.epochs)
            return fit_stage(
                name,
                model,
                variant,
                net,
                loss,
                frames,
                plan,
                device,
                p,
                ctx.seed,
                ctx.rng(f"{name}-samples"),
                lambda i: ctx.rng(f"{name}-epoch", i),
                log_fn=lambda _: bar.advance(task),
                member=member,
            )

    def train_member(m: int, prior: list[dict[str, torch.Tensor]] | None, prior_threshold: float | None) -> _Member:
        """Ensemble member m (0: the only one of a one-network model), from the prior model's member m where the
        variant starts from one; its summary goes into `summary` under each stage's name (@m for m > 0)."""
        sim_key, real_key = summary_key("sim", m), summary_key("real", m)
        torch.manual_seed(member_seed(torch_seed(ctx.seed, p.seed), m))  # the initial weights
        net = variant.net_config(NetConfig())
        loss = variant.loss_config(LossConfig(force_unit=p.force_unit))
        model = ContactFieldNet(net)
        curves: list[dict] = []
        threshold: float | None = None
        gains: dict[str, float] = {}  # force gain folded in after each stage (learning/force_gain.py)
        if prior is not None:  # the model carries these weights into its real stage
            model.load_state_dict(prior[m])
            threshold = prior_threshold
            summary[sim_key] = {"from": variant.init_from}
        elif variant.sim_stage:
            sim = sides("sim")
            # geometric domain randomisation (off by default): once per sample, before the indices are computed
            frames = perturb_frames(
                sim.source.inputs(sim.fit), GeometryAugment(**p.geometry.model_dump()), ctx.rng("sim-geometry")
            )
            net = start_at_prior(model, net, loss, frames)
            c, summary[sim_key] = fit("sim", model, net, loss, frames, Schedule(p.sim, p.sim.lr, p.sim.epochs), m)
            curves += c
            cal = calibrate(
                model,
                variant,
                net,
                sim.source.inputs(sim.calibration),
                sim.calibration_groups,
                p.sim.batch,
                device,
                p,
                ctx.rng("sim-threshold"),
            )
            threshold, gains[sim_key] = cal.threshold, cal.gain
            summary[sim_key]["chosen_threshold"] = cal.chosen
        if variant.real_stage:
            pretrained = variant.sim_stage or variant.init_from is not None
            real = sides("real")
            rehearsal = (
                _rehearsal(sides("sim"), p.rehearsal_frames, ctx.rng("rehearsal"))
                if pretrained and p.rehearsal_frames
                else []
            )
            frames = real.source.inputs(real.fit) + rehearsal
            if not pretrained:
                net = start_at_prior(model, net, loss, frames)
            c, summary[real_key] = fit("real", model, net, loss, frames, real_schedule(p, pretrained), m)
            summary[real_key]["rehearsal_frames"] = len(rehearsal)
            curves += [{**r, "epoch": r["epoch"] + (p.sim.epochs if variant.sim_stage else 0)} for r in c]
            cal = calibrate(
                model,
                variant,
                net,
                real.source.inputs(real.calibration),
                real.calibration_groups,
                p.real.batch,
                device,
                p,
                ctx.rng("real-threshold"),
                previous=threshold,
            )
            threshold, gains[real_key] = cal.threshold, cal.gain
            summary[real_key]["chosen_threshold"] = cal.chosen
        if m:  # a member's own curve (the plots draw one line per stage name)
            curves = [{**r, "stage": summary_key(r["stage"], m), "member": m} for r in curves]
        return _Member(model, net, loss, curves, threshold, gains)

    with torch_threads(p.threads):
        prior, prior_threshold = None, None
        if variant.init_from:
            prior_dir = ctx.read_variant_dir("model", variant.init_from)
            prior_config = _prior(prior_dir, variant.name, variant.init_from, p)
            try:
                prior = member_states(load_weights(prior_dir), prior_config.members)
            except ValueError as exc:
                raise UserError(f"train@{variant.name}: models/{variant.init_from}: {exc}") from None
            prior_threshold = prior_config.threshold
            if len(prior) != p.members:
                raise UserError(
                    f"train@{variant.name}: train.members: expected the {len(prior)} member(s) of "
                    f"models/{variant.init_from}, found {p.members}; retrain {variant.init_from} at "
                    f"train.members {p.members}, or set train.members to {len(prior)}"
                )
        members = [train_member(m, prior, prior_threshold) for m in range(p.members)]
        first = members[0]
        model = first.network if p.members == 1 else ContactFieldEnsemble.of([m.network for m in members])
        config = ModelConfig(
            variant=variant,
            net=first.net,
            threshold=first.threshold,
            force_gain={k: v for m in members for k, v in m.gains.items()},
            loss=first.loss,
            parameters=count_parameters(model),
            device=device,
            # how the model's input clouds are built around the tool, so a model directory alone can be run
            # (scf predict)
            # what the rig's markers go through: the matrices only where the session fitted them
            cloud=Cloud(p.env_points, p.env_radius, p.tactile_reference, markers.how),
            summary={k: {kk: vv for kk, vv in v.items() if kk != "seconds"} for k, v in summary.items()},
            members=p.members if p.members > 1 else None,
        )
        config.write(ctx.output_dir("model"), model)
    curves = [r for m in members for r in m.curves]
    ctx.write_json("curves", {"variant": variant.name, "curves": curves})
    for k, v in summary.items():  # wall time goes to the console, never into an artifact (bytes must repeat)
        if "seconds" in v:
            print(
                f"{ctx.stage.run_name}: {k} stage {v['train_frames']} frames x {v['epochs']} epochs "
                f"in {v['seconds']:.1f} s"
            )
