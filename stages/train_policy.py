"""Stage `train-policy@<variant>`: the diffusion policy on the expert's demonstrations → artifacts/policies/<variant>/.

Every variant reads the same demonstrations and trains the same network with the same schedule and seed; only
the per-point channels differ (learning.policy.features). A contact-field variant runs its model (train@<model>)
on every demonstration step's marker stream, as it will at every control step in closed loop. Where policy.tasks
lists draw or peel, the variant's drawing or peeling policy is trained beside it on task_demos.zarr's rows of the
task (<variant>/draw, <variant>/peel).
docs/policy.md.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.context import StageContext
from pipeline.errors import UserError
from schemas.base import config_from
from schemas.params import LabelProbParams, TrainParams
from schemas.params.policy import PolicyParams

# torch, diffusers and the contact-field model take about 9 s of CPU to import: a variant DVC runs that the config
# does not ask for writes its note without them, so the policy modules are imported where they are used
if TYPE_CHECKING:
    from learning.policy.agent import ModelField, StepInputs
    from learning.policy.features import PolicyVariant
    from learning.policy.network import PolicyNetConfig
    from physics.calibration import MarkerCalibration
    from pipeline.store import Artifact

#: the stage's random streams: the contact-field model's environment points on the demonstrations
RNG_STREAMS = {"field": 0}


def device_of(option: str | None, p: PolicyParams) -> str:
    """The device asked for on the command line, else the params'; cuda only where torch sees one."""
    import torch

    device = option or p.device
    if device == "cuda" and not torch.cuda.is_available():
        raise UserError("train-policy: --device cuda requested, but torch sees no CUDA device")
    return str(device)


#: the tasks beyond scraping a policy is trained on (where policy.tasks lists them), and the category of their tools
#: (peeling's cloud holds the rig's scan of the carrot in the table patch's place: learning.policy.features)
POLICY_TASKS = {"draw": "crayon", "peel": "peeler"}


def scan_parts(part: np.ndarray, category: str = "scraper") -> np.ndarray:
    """(P, 3) one-hot of each scanned point's part over its category's parts, in the order physics.tools lists them
    (a crayon's two fill the first two columns), so every task's cloud has the same channels (docs/policy.md:
    every variant sees the same semantic field, so it cannot decide a comparison)."""
    from physics.tools import CATEGORY_PARTS, PART_NAMES

    names = [PART_NAMES.index(p) for p in CATEGORY_PARTS[category]]
    onehot = (np.asarray(part)[:, None] == np.array(names)[None, :]).astype(np.float64)
    return np.pad(onehot, ((0, 0), (0, 3 - len(names))))


def needs_model(variant: PolicyVariant) -> bool:
    """Whether the variant's channels come from a trained contact-field model (train@<field>)."""
    return variant.field not in (None, "oracle")


def field_for(model_dir: Path, rng: np.random.Generator, train: TrainParams) -> ModelField:
    """A variant's contact-field model (the directory train@<field> wrote) with the generator of its clouds."""
    from learning.policy.agent import ModelField
    from learning.predict import load_model

    return ModelField(load_model(model_dir), rng, train.env_points, train.env_radius)


def demo_steps(
    demos: Artifact,
    markers: MarkerCalibration,
    label_prob: Any | None,
    rows: range | None = None,
    category: str = "scraper",
) -> list[StepInputs]:
    """Every step of the demonstrations `rows` (all by default) as the rig reported it, in row order (markers
    calibrated to the simulator's scale by `markers`), a peeler's with its demo's scan of the carrot; with `label_prob`
    (oracle-cf) each carries the world's contact field from the truth recorded apart (on peeling the carrot's
    true body and force)."""
    from learning.policy.agent import StepInputs
    from physics.policy_env.peel import Carrot, carrot_sdf
    from physics.policy_env.peel import oracle_contact as peel_oracle
    from physics.policy_env.scrape import oracle_contact

    a = {
        k: demos.numpy(k)
        for k in (
            "tool_pose",
            "hand_pose",
            "markers",
            "true_tool_pose",
            "true_force",
            "step_frame",
            "command_pose",
            "frame_start",
            "frame_stop",
            "step_start",
            "step_stop",
            "scan_points",
            "scan_part",
            "table_observed",
            "table_z",
            "grasp_half_gap",
            # peeling's carrot: the rig's scan and the true body (task_demos.zarr only)
            *(("carrot_points", "carrot") if category == "peeler" else ()),
        )
    }
    out = []
    for e in range(len(a["step_start"])) if rows is None else rows:
        f0 = int(a["frame_start"][e])
        stream = markers(a["markers"][f0 : int(a["frame_stop"][e])])
        parts, scan = scan_parts(a["scan_part"][e], category), a["scan_points"][e].astype(np.float64)
        carrot = a["carrot_points"][e].astype(np.float64) if category == "peeler" else None
        sdf = (
            carrot_sdf(Carrot.from_params(a["carrot"][e], float(a["table_z"][e])))
            if carrot is not None and label_prob is not None
            else None
        )
        for s in range(int(a["step_start"][e]), int(a["step_stop"][e])):
            f = int(a["step_frame"][s])
            if label_prob is None:
                truth = None
            elif sdf is not None:
                truth = peel_oracle(
                    scan, a["true_tool_pose"][f], sdf, a["true_force"][f], label_prob.k, label_prob.half_gap
                )
            else:
                truth = oracle_contact(
                    scan,
                    a["true_tool_pose"][f],
                    float(a["table_z"][e]),
                    a["true_force"][f],
                    label_prob.k,
                    label_prob.half_gap,
                )
            out.append(
                StepInputs(
                    scan,
                    parts,
                    a["tool_pose"][f],
                    a["hand_pose"][f],
                    a["command_pose"][s],
                    stream,
                    f - f0,
                    float(a["table_observed"][e]),
                    float(a["grasp_half_gap"][e]),
                    truth,
                    carrot,
                )
            )
    return out


def net_config(p: PolicyParams, variant: PolicyVariant) -> PolicyNetConfig:
    from learning.policy.features import LOW_DIM
    from learning.policy.network import PolicyNetConfig
    from physics.policy_env.scrape import ACTION_DIM

    return config_from(PolicyNetConfig, p.network, point_channels=variant.width, low_dim=LOW_DIM, action_dim=ACTION_DIM)


def run(ctx: StageContext) -> None:
    p = ctx.section_as(PolicyParams)
    name = ctx.stage.variant
    # DVC runs every variant of the foreach: the ones not asked for only say so
    if name not in p.variants:
        out = ctx.output_dir("policy_model")
        (out / "config.json").write_text(
            json.dumps(
                {"variant": name, "trained": False, "reason": "not in policy.variants"}, indent=1, sort_keys=True
            )
        )
        return
    from learning.policy.diffusion import DiffusionConfig, save_policy, train_policy
    from learning.policy.features import POLICY_VARIANTS
    from learning.train import torch_threads
    from stages.datasets import check_model_calibration, marker_calibration

    variant = POLICY_VARIANTS[name]
    with torch_threads(p.threads):
        demos = ctx.read("policy_demos")
        markers = marker_calibration(ctx.read_json("calibration"), ctx.params.train)
        field = (
            field_for(ctx.read_variant_dir("model", variant.field), ctx.rng("field"), ctx.params.train)
            if needs_model(variant)
            else None
        )
        if field is not None:
            check_model_calibration(field.model.config, markers, f"train-policy: models/{variant.field}")
        tasks = [t for t in p.tasks[1:] if t in POLICY_TASKS]
        # scraping's policy in the directory itself, a task's beside it in <variant>/<task>: the same network,
        # schedule and seed, so a task's policy differs from scraping's in its demonstrations only
        jobs: list[tuple[str | None, Artifact, range | None, str]] = [(None, demos, None, "scraper")]
        if tasks:
            task_demos = ctx.read("policy_task_demos")
            jobs += [(t, task_demos, task_rows(task_demos, t), POLICY_TASKS[t]) for t in tasks]
        out = ctx.output_dir("policy_model")
        for task, source, rows, category in jobs:
            data = training_windows(source, markers, variant, field, p, ctx.params.label_prob, rows, category)
            policy, losses = train_policy(
                net_config(p, variant),
                config_from(DiffusionConfig, p.diffusion),
                data,
                p.seed,
                device_of(ctx.options.get("device"), p),
            )
            extra: dict[str, Any] = {
                "trained": True,
                "variant": variant.name,
                "field": variant.field,
                "channels": list(variant.channels),
                "n_action": p.network.n_action,
                "samples": len(data),
                "final_loss": round(float(np.mean(losses[-10:])), 6),
            }
            save_policy(policy, out if task is None else out / task, extra | ({} if task is None else {"task": task}))


def task_rows(task_demos: Artifact, task: str) -> range:
    """The demonstrations of `task` in task_demos.zarr, which the demos stage writes task after task."""
    from schemas.policy import TASK_DEMO_TASKS

    rows = np.flatnonzero(task_demos.numpy("task") == TASK_DEMO_TASKS.index(task))
    if not len(rows):
        raise UserError(f"train-policy: policy_task_demos: expected demonstrations of {task}, found none")
    if np.any(np.diff(rows) != 1):
        raise UserError(f"train-policy: policy_task_demos: expected {task}'s demonstrations in one run of rows")
    return range(int(rows[0]), int(rows[-1]) + 1)


def training_windows(
    demos: Artifact,
    markers: MarkerCalibration,
    variant: PolicyVariant,
    field: ModelField | None,
    p: PolicyParams,
    label_prob: LabelProbParams,
    rows: range | None = None,
    category: str = "scraper",
) -> Any:
    """The demonstrations `rows` (all by default) as the variant sees them, cut into the policy's (T_obs, horizon)
    training windows."""
    from learning.policy.agent import step_view, windows
    from learning.policy.features import cloud, low_dim

    clouds, lows = [], []
    for s in demo_steps(demos, markers, label_prob if variant.field == "oracle" else None, rows, category):
        view = step_view(variant, s, field)
        clouds.append(cloud(variant, view))
        lows.append(low_dim(view))
    starts, stops = demos.numpy("step_start"), demos.numpy("step_stop")
    if rows is not None:
        starts, stops = starts[rows.start : rows.stop], stops[rows.start : rows.stop]
    # the clouds are the rows' steps only: index the actions and windows from the rows' first step
    s0 = int(starts[0])
    n = p.network
    return windows(
        np.stack(clouds),
        np.stack(lows),
        demos.numpy("action")[s0 : int(stops[-1])],
        starts - s0,
        stops - s0,
        n.n_obs,
        n.horizon,
    )
