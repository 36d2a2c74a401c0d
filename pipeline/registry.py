"""The stage registry: the single source of truth for the DAG.

The CLI (`scf run stage`, `scf stages`) and dvc.yaml (`scf dvc sync`) are both derived from the two
tables below. Stage modules are imported lazily by name, so listing the DAG never imports pybullet,
torch or open3d.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Literal

from pipeline.errors import UserError
from schemas.artifacts import ArtifactSpec
from schemas.policy import POLICY_FIELD_MODELS, POLICY_VARIANTS
from schemas.variants import INIT_FROM, VARIANTS


@dataclass(frozen=True)
class ArtifactRef:
    key: str
    path: str  # relative to the repository root
    schema: str | None = None  # "module:NAME" of its ArtifactSpec; None for plain files and directories
    kind: Literal["zarr", "json", "dir", "file"] = "zarr"
    axes: tuple[str, str] | None = None  # (x, y) fields of a DVC plot's records

    @property
    def spec(self) -> ArtifactSpec | None:
        if self.schema is None:
            return None
        module, name = self.schema.split(":")
        return getattr(importlib.import_module(module), name)

    @property
    def schema_module(self) -> str | None:
        return self.schema.split(":")[0] if self.schema else None


@dataclass(frozen=True)
class Stage:
    name: str  # kebab-case, as typed in `scf run stage NAME`
    module: str  # python module holding `run(ctx)`
    sections: tuple[str, ...]  # params.yaml sections (snake_case) the stage reads, besides `seed`
    inputs: tuple[str, ...]  # artifact keys
    outputs: tuple[str, ...]
    description: str
    metrics: tuple[str, ...] = ()  # output keys DVC should treat as metrics
    extra_deps: tuple[str, ...] = ()  # data paths read besides artifacts (e.g. worlds/)
    variants: tuple[str, ...] = ()  # a DVC foreach stage: one run per variant, named NAME@VARIANT
    variant_inputs: dict[str, tuple[str, ...]] = field(default_factory=dict)  # variant -> variants it reads
    plots: tuple[str, ...] = ()  # output keys DVC should treat as plots
    every_variant: tuple[str, ...] = ()  # variant artifacts (e.g. model) the stage reads for every variant
    # of an every_variant artifact, only these variants (default: all the producing stage's)
    some_variants: dict[str, tuple[str, ...]] = field(default_factory=dict)
    variant: str | None = None  # set on the instance `get_stage("NAME@VARIANT")` returns

    @property
    def run_name(self) -> str:
        return f"{self.name}@{self.variant}" if self.variant else self.name

    def path(self, key: str, variant: str | None = None) -> str:
        """An artifact's path, with {variant} filled in for this run (or for `variant`)."""
        return artifact(key).path.format(variant=variant or self.variant or "${key}")

    def built_on(self, variant: str) -> list[str]:
        """The model directories of the variants `variant` starts from (aligned: sim-only's)."""
        return [
            self.path(k, r)
            for r in self.variant_inputs.get(variant, ())
            for k in self.outputs
            if artifact(k).kind == "dir"
        ]

    @property
    def section(self) -> str | None:
        """The stage's main section (the first)."""
        return self.sections[0] if self.sections else None

    def every_variant_paths(self) -> list[str]:
        """The paths of the `every_variant` artifacts, each over the variants of the stage that writes it (a
        contact-field model over the train variants, a policy over the train-policy variants)."""
        return [self.path(k, v) for k in self.every_variant for v in self.some_variants.get(k, producer_variants(k))]

    def rng_streams(self) -> Mapping[str, int]:
        """The module's named random streams, RNG_STREAMS: name -> the first item index of the stage's
        generators it takes (StageContext.rng); none by default."""
        return getattr(importlib.import_module(self.module), "RNG_STREAMS", {})


ARTIFACTS: dict[str, ArtifactRef] = {
    a.key: a
    for a in (
        ArtifactRef("tools", "artifacts/tools.zarr", "schemas.tools:TOOLS"),
        ArtifactRef("dynamics", "artifacts/sim/dynamics.zarr", "schemas.dynamics:DYNAMICS"),
        ArtifactRef("tactile", "artifacts/sim/tactile.zarr", "schemas.tactile:TACTILE"),
        ArtifactRef("label_prob", "artifacts/sim/label_prob.zarr", "schemas.labels:LABEL_PROB"),
        ArtifactRef("label_force", "artifacts/sim/label_force.zarr", "schemas.labels:LABEL_FORCE"),
        ArtifactRef("measured", "artifacts/real/measured.zarr", "schemas.measurement:MEASURED"),
        ArtifactRef("calibration_recording", "artifacts/real/calibration.zarr", "schemas.measurement:CALIBRATION"),
        ArtifactRef("oracle", "artifacts/real/oracle.zarr", "schemas.oracle:ORACLE"),
        ArtifactRef("calibration", "artifacts/real/calibration.json", kind="json"),
        ArtifactRef("real_labels", "artifacts/real/labels.zarr", "schemas.real:REAL_LABELS"),
        ArtifactRef("model", "artifacts/models/{variant}", kind="dir"),
        ArtifactRef("curves", "artifacts/plots/train-{variant}.json", kind="json", axes=("epoch", "train_loss")),
        ArtifactRef("eval_metrics", "artifacts/eval/metrics.json", kind="json"),
        ArtifactRef("eval_tables", "artifacts/eval/tables.md", kind="file"),
        ArtifactRef("eval_frames", "artifacts/eval/frames.zarr", "schemas.evaluation:EVAL_FRAMES"),
        ArtifactRef("eval_views", "artifacts/eval/views", kind="dir"),
        ArtifactRef("report", "artifacts/report/index.html", kind="file"),
        ArtifactRef("replay", "artifacts/real/replay.zarr", "schemas.replay:REPLAY"),
        ArtifactRef("diagnose", "artifacts/diagnose/diagnose.json", kind="json"),
        ArtifactRef("diagnose_metrics", "artifacts/diagnose/metrics.json", kind="json"),
        ArtifactRef("diagnose_steps", "artifacts/diagnose/steps.json", kind="json", axes=("step", "heldout_rmse")),
        ArtifactRef("diagnose_plots", "artifacts/diagnose/plots", kind="dir"),
        ArtifactRef("semantic_parts", "artifacts/semantic/parts.zarr", "schemas.semantic:PARTS"),
        ArtifactRef("semantic_metrics", "artifacts/semantic/metrics.json", kind="json"),
        ArtifactRef("semantic_model", "artifacts/semantic/model.pt", kind="file"),
        ArtifactRef("crayon_side_metrics", "artifacts/crayon_side/metrics.json", kind="json"),
        ArtifactRef("crayon_side_trials", "artifacts/crayon_side/trials.json", kind="json"),
        ArtifactRef("fields_sim", "artifacts/fields/sim.zarr", "schemas.fields:SIM_FIELDS"),
        ArtifactRef("fields_measured", "artifacts/fields/measured.zarr", "schemas.fields:MEASURED_FIELDS"),
        ArtifactRef("policy_demos", "artifacts/policy/demos.zarr", "schemas.policy:DEMOS"),
        ArtifactRef("policy_demo_metrics", "artifacts/policy/demos.json", kind="json"),
        ArtifactRef("policy_task_demos", "artifacts/policy/task_demos.zarr", "schemas.policy:TASK_DEMOS"),
        ArtifactRef("policy_model", "artifacts/policies/{variant}", kind="dir"),
        ArtifactRef("policy_metrics", "artifacts/policy/metrics.json", kind="json"),
        ArtifactRef("policy_trials", "artifacts/policy/trials.json", kind="json"),
    )
}

STAGES: tuple[Stage, ...] = (
    Stage(
        name="tools",
        module="stages.tools",
        sections=("tools",),
        inputs=(),
        outputs=("tools",),
        description="procedural scrapers, crayons and peelers: meshes, hulls, points, parts, mass, grasp",
    ),
    Stage(
        name="simulate",
        module="stages.simulate",
        sections=("scene", "episodes"),
        inputs=("tools",),
        outputs=("dynamics",),
        description="pybullet episodes: poses, in-hand displacement, grasp wrench, pad loads, contact manifolds",
    ),
    Stage(
        name="tactile",
        module="stages.tactile",
        sections=("sensor",),
        inputs=("dynamics",),
        outputs=("tactile",),
        description="GelSight marker field from the pad loads: base model, effects, paper's filters",
    ),
    Stage(
        name="label-prob",
        module="stages.label_prob",
        sections=("label_prob",),
        inputs=("tools", "dynamics"),
        outputs=("label_prob",),
        description="contact probability of every tool point from its Open3D signed distance",
    ),
    Stage(
        name="label-force",
        module="stages.label_force",
        sections=("label_force",),
        inputs=("tools", "dynamics", "label_prob"),  # reads label-prob's signed distances (docs/decisions.md #13)
        outputs=("label_force",),
        description="contact forces extrapolated from the manifold to every tool point",
    ),
    Stage(
        name="measure",
        module="stages.measure",
        sections=("measure", "label_prob", "label_force"),
        inputs=(),
        outputs=("measured", "calibration_recording", "oracle"),
        description="real measurements: a recording directory (import) or a synthetic world with hidden effects",
        extra_deps=("worlds",),
    ),
    Stage(
        name="calibrate",
        module="stages.calibrate",
        sections=("calibrate",),
        inputs=("calibration_recording",),
        outputs=("calibration",),
        description="scalar scale between the tactile wrench and the known applied wrench",
    ),
    Stage(
        name="label-real",
        module="stages.label_real",
        sections=("label_real", "label_prob"),  # the same probability shape as the sim labels
        inputs=("measured", "calibration"),
        outputs=("real_labels",),
        description="pseudo ground truth: heuristic contact probability and per-frame SOCP forces",
    ),
    Stage(
        name="replay",
        module="stages.replay",
        sections=("replay", "scene", "sensor"),
        inputs=("measured",),
        outputs=("replay",),
        description="measured episodes through the model's pads and sensor, for diagnose",
    ),
    Stage(
        name="diagnose",
        module="stages.diagnose",
        # sensor: the model's effects; replay: the filters setting; train: the remedies already applied
        sections=("diagnose", "sensor", "replay", "train"),
        # tactile, dynamics, calibration: the rest check; tools, dynamics: the geometry check
        inputs=("measured", "replay", "tactile", "dynamics", "calibration", "tools"),
        outputs=("diagnose", "diagnose_metrics", "diagnose_steps", "diagnose_plots"),
        metrics=("diagnose_metrics",),
        plots=("diagnose_steps",),
        description="residual of measured vs replayed markers: where it fails, which effect is missing",
    ),
    Stage(
        name="train",
        module="stages.train",
        sections=("train", "episodes"),  # episodes: the training and held-out heights of the real split
        inputs=("tools", "dynamics", "tactile", "label_prob", "label_force", "measured", "calibration", "real_labels"),
        outputs=("model", "curves"),
        plots=("curves",),
        description="contact-field model, one variant per run: sim pre-training, real alignment",
        variants=VARIANTS,
        variant_inputs={v: (src,) for v, src in INIT_FROM.items()},  # a variant reads the model it starts from
    ),
    Stage(
        name="evaluate",
        module="stages.evaluate",
        sections=("evaluate", "train", "episodes"),  # train/episodes: the shared splits
        inputs=(
            "tools",
            "dynamics",
            "tactile",
            "label_prob",
            "label_force",
            "measured",
            "calibration",
            "real_labels",
            "oracle",
        ),
        outputs=("eval_metrics", "eval_tables", "eval_frames", "eval_views"),
        metrics=("eval_metrics",),
        description="every variant on sim, real scrapers, real crayons, real peelers; intervals, paired tests",
        every_variant=("model",),
    ),
    Stage(
        name="semantic",
        module="stages.semantic",
        sections=("semantic",),
        inputs=("tools", "measured", "oracle"),
        outputs=("semantic_parts", "semantic_metrics", "semantic_model"),
        metrics=("semantic_metrics",),
        description="part segmentation (PointNet++): part probabilities of every sim and measured tool, mIoU",
    ),
    Stage(
        name="crayon-side",
        module="stages.crayon_side",
        sections=("crayon_side", "tools"),  # tools: the crayons' generator (ranges, points, density)
        inputs=("semantic_model", "semantic_parts"),  # parts: the part names and the model's feature source
        outputs=("crayon_side_metrics", "crayon_side_trials"),
        metrics=("crayon_side_metrics",),
        description="which end of a crayon to approach, with and without the semantic field; Wilson, Fisher",
    ),
    Stage(
        name="fields",
        module="stages.fields",
        sections=("fields", "train", "episodes"),  # train/episodes: the shared splits, the clouds' environment points
        inputs=(
            "tools",
            "dynamics",
            "tactile",
            "label_prob",
            "label_force",
            "measured",
            "calibration",
            "semantic_parts",
        ),
        outputs=("fields_sim", "fields_measured"),
        description="the SCField export: a model's contact field and the part probabilities per frame and point",
        every_variant=("model",),  # the registry names no single variant's model: fields.variant picks one of them
    ),
    Stage(
        name="demos",
        module="stages.demos",
        sections=("policy", "measure"),  # measure: the world the trials run in
        inputs=("tools",),
        outputs=("policy_demos", "policy_demo_metrics", "policy_task_demos"),
        metrics=("policy_demo_metrics",),
        description=(
            "closed-loop demonstrations (scraping; drawing and peeling where policy.tasks lists them) by "
            "force-regulating experts in the measurement world"
        ),
        extra_deps=("worlds",),
    ),
    Stage(
        name="train-policy",
        module="stages.train_policy",
        sections=("policy", "train", "label_prob"),  # train: the contact field's clouds; label_prob: the oracle's
        inputs=("policy_demos", "policy_task_demos", "calibration"),  # task demos: drawing's policy
        outputs=("policy_model",),
        description="diffusion policy on the demonstrations, one observation variant per run (per-point channels); "
        "a drawing policy beside it where policy.tasks lists draw",
        variants=POLICY_VARIANTS,
        every_variant=("model",),  # a contact-field variant runs its train@<model> on every demonstration step
        some_variants={"model": POLICY_FIELD_MODELS},
    ),
    Stage(
        name="rollout",
        module="stages.rollout",
        sections=("policy", "measure", "train", "label_prob"),  # as train-policy, and the world the trials run in
        # demos: the blind policy's mean actions
        inputs=("tools", "calibration", "policy_demos", "policy_task_demos"),
        outputs=("policy_metrics", "policy_trials"),
        metrics=("policy_metrics",),
        description=(
            "every policy variant in closed loop on paired scraping trials: SR, Eff, Eff Norm, McNemar; the expert, "
            "the blind baseline and (on drawing) the variants' drawing policies on drawing and peeling where "
            "policy.tasks lists them"
        ),
        extra_deps=("worlds",),
        every_variant=("model", "policy_model"),
        some_variants={"model": POLICY_FIELD_MODELS},
    ),
    Stage(
        name="report",
        module="stages.report",
        sections=("train",),  # the environment points of the first screen's frame, predicted as evaluate does
        inputs=(
            "eval_metrics",
            "eval_tables",
            "eval_frames",
            "eval_views",
            "calibration",
            "dynamics",  # the sim episodes left out as implausible, in the data-quality chapter
            "diagnose",
            "diagnose_plots",
            "fields_measured",
            "semantic_metrics",
            "crayon_side_metrics",
            "measured",
            "oracle",
            "real_labels",
            "policy_metrics",  # the policy chapter: Tables III–V and a rollout per task
            "policy_trials",
            "policy_demo_metrics",
        ),
        outputs=("report",),
        description="one offline HTML page that opens with the answer (headline vs the paper, a real frame by aligned "
        "and sim-only, the diagnosis, the next command), then results, failures, diagnose and the loop, "
        "the SCField and semantic field, the policy's Tables III–V, calibration, the full tables",
        extra_deps=("loop.json",),  # `scf loop record` writes it; the report draws its steps
        every_variant=("curves", "model"),  # model: aligned and sim-only predict the first screen's frame
    ),
)


def producer_variants(key: str) -> tuple[str, ...]:
    """The variants of the foreach stage that writes `key`."""
    return next(s.variants for s in STAGES if key in s.outputs)


def stage_names() -> list[str]:
    """Every runnable name: plain stages, and NAME@VARIANT for each variant of a foreach stage."""
    return [n for s in STAGES for n in ([f"{s.name}@{v}" for v in s.variants] or [s.name])]


def get_stage(name: str) -> Stage:
    base, _, variant = name.partition("@")
    for stage in STAGES:
        if stage.name == base and bool(variant) == bool(stage.variants):
            if variant and variant not in stage.variants:
                raise UserError(f"unknown variant {variant!r} of {base}; known: {', '.join(stage.variants)}")
            return replace(stage, variant=variant or None)
    raise UserError(f"unknown stage {name!r}; known stages: {', '.join(stage_names())}")


def artifact(key: str) -> ArtifactRef:
    return ARTIFACTS[key]


def artifact_for_path(path: str) -> ArtifactRef | None:
    norm = path.rstrip("/")
    return next((a for a in ARTIFACTS.values() if norm.endswith(a.path)), None)
