"""Params section `train`: the two-stage schedule (the paper's appendix table), sized for the demo by default.

Paper scale (params/paper.yaml): 400 + 60 epochs, batch 320 / 128, every frame.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.base import StrictModel


class StageSchedule(StrictModel):
    frames: int = Field(ge=1, le=10_000_000, description="frames drawn for training (all if fewer exist)")
    epochs: int = Field(ge=0, le=10_000)
    batch: int = Field(ge=1, le=4096)
    lr: float = Field(gt=0.0, le=1.0)
    translation: float = Field(ge=0.0, le=1.0, description="augmentation: uniform shift per axis (m)")
    rotation_deg: float = Field(ge=0.0, le=180.0, description="augmentation: rotation about z (deg)")
    warmup_steps: int = Field(0, ge=0, le=1_000_000, description="optimizer steps of linear lr warm-up (0: none)")
    average: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description=(
            "fraction of the stage's last optimizer steps whose weights are averaged into the saved model "
            "(stochastic weight averaging; 0: the last weights, the paper's)"
        ),
    )


class GeometryParams(StrictModel):
    """Geometric domain randomisation of the sim stage's samples (learning/clouds.py `GeometryAugment`; 0: off,
    the paper's exact simulated geometry). Drawn once per sample, labels those of the true geometry."""

    rotation_deg: float = Field(
        0.0,
        ge=0.0,
        le=10.0,
        description=(
            "std (deg) per axis of a random rotation of the tool cloud about the grasp centre (a tool-pose error)"
        ),
    )
    translation: float = Field(0.0, ge=0.0, le=0.02, description="std (m) per axis of a random shift of the tool cloud")
    table: float = Field(
        0.0, ge=0.0, le=0.02, description="std (m) of a random z shift of the environment (table-height error)"
    )
    one_sided: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description=(
            "probability of a one-camera view: tool points facing away from a random camera dropped, the rest redrawn "
            "to the point count"
        ),
    )


class TrainParams(StrictModel):
    device: Literal["cpu", "cuda"] = Field("cpu", description="`scf run stage train@X --device cuda` overrides")
    # demo lrs are the paper's scaled to the demo's batches and step counts (docs/decisions.md); the
    # paper's 1e-4 / 5e-6 at batch 320 / 128 are in params/paper.yaml
    sim: StageSchedule = StageSchedule(
        frames=1024, epochs=1, batch=8, lr=5e-4, translation=0.1, rotation_deg=30.0, warmup_steps=8, average=0.5
    )
    real: StageSchedule = StageSchedule(
        frames=128, epochs=1, batch=8, lr=1e-4, translation=0.05, rotation_deg=15.0, warmup_steps=4
    )
    scratch_lr: float | None = Field(
        5e-4, gt=0.0, le=1.0, description="lr of a real stage trained from scratch (real-only); null: sim.lr"
    )
    scratch_epochs: int | None = Field(
        4, ge=0, le=10_000, description="epochs of a real stage trained from scratch; null: sim.epochs"
    )
    rehearsal_frames: int = Field(
        128,
        ge=0,
        le=10_000_000,
        description=(
            "sim training frames mixed into a pre-trained model's real stage, so the categories the real set lacks "
            "stay learned (docs/decisions.md); 0: the paper's pure fine-tune"
        ),
    )
    fine_tune_weight: float = Field(
        0.5,
        gt=0.0,
        le=1.0,
        description=(
            "a pre-trained model's real stage saves (1 - w) x its pre-trained weights + w x its fine-tuned ones "
            "(WiSE-FT), keeping what the real set cannot teach, e.g. crayons (docs/decisions.md #35); 1: the "
            "fine-tuned weights, the paper's"
        ),
    )
    fold_threshold: bool = Field(
        True,
        description=(
            "fold each stage's calibrated decision threshold into the probability head (a logit offset, as the force "
            "gain is folded into the force head), so the paper's c >= 0.5 is the calibrated decision and F1 equals "
            "f1_cal (docs/decisions.md #58); false: the head as trained, the threshold beside it"
        ),
    )
    val_fraction: float = Field(
        0.2,
        ge=0.0,
        le=0.5,
        description=(
            "the test split: this fraction of the sim tools (of every category) and of the real scraper episodes at "
            "the training heights (the name is the historical one, docs/decisions.md #28)"
        ),
    )
    jitter: float = Field(
        0.001, ge=0.0, le=0.05, description="point jitter (m); the paper's 0.01 exceeds the 5 mm contact scale"
    )
    tactile_noise: float = Field(0.001, ge=0.0, le=1.0, description="noise on marker features (mm)")
    env_points: int = Field(512, ge=16, le=4096)
    env_radius: float = Field(0.1, ge=0.01, le=1.0, description="environment points within this of the tool (m)")
    weight_decay: float = Field(1e-2, ge=0.0, le=1.0)
    plateau_patience: int = Field(10, ge=0, le=1000)
    plateau_factor: float = Field(0.5, gt=0.0, lt=1.0)
    force_unit: float = Field(
        0.01, gt=0.0, le=10.0, description="N: the force-magnitude loss compares |f| / force_unit (the paper's is 1 N)"
    )
    tactile_calibration: Literal["scalar", "matrix"] = Field(
        "scalar",
        description=(
            "how the rig's markers reach the models in the simulator's units: times calibrate's scalar, or through "
            "each pad's calibration matrix (a format-2 session; a format-1 one has only the scalar), as the SOCP's "
            "wrench is; recorded in the model's config.json (docs/decisions.md #62)"
        ),
    )
    tactile_reference: Literal["absolute", "rest"] = Field(
        "absolute",
        description=(
            "the marker history the model sees: absolute, as the sensor reports it (the paper's), or rest, minus the "
            "mean of the episode's first frames before contact, which removes preload and depth baselines; recorded "
            "in the model's config.json, so evaluate and scf predict use the same (docs/robustness.md)"
        ),
    )
    geometry: GeometryParams = GeometryParams()
    seed: int = Field(
        0,
        ge=0,
        le=99,
        description=(
            "the training run's own seed: 0 is the pipeline seed's run; another value trains the same frames and "
            "samples from other initial weights, augmentations and batch order (seed repeats: `dvc exp run -S "
            "train.seed=1`, docs/closing-the-gap.md)"
        ),
    )
    data_seed: int | None = Field(
        None,
        ge=0,
        le=99,
        description=(
            "the seed of the augmentations and the batch order alone, where it differs from train.seed (which then "
            "moves the initial weights and torch's draws only): one source of the training's spread at a time "
            "(docs/benchmark.md); None: train.seed"
        ),
    )
    members: int = Field(
        1,
        ge=1,
        le=16,
        description=(
            "contact-field networks per model, each trained from its own seeds (initial weights, augmentations, "
            "batch order) on the same frames, their probabilities and forces averaged: an ensemble that spreads "
            "less over training seeds than one network, at members x the training time (docs/decisions.md #58)"
        ),
    )
    threads: int = Field(
        1,
        ge=0,
        le=256,
        description=(
            "torch CPU threads of a train stage (0: torch's default, every core). The weights repeat bit for bit "
            "at a given count, so it is a param, never the scheduler's choice: `scf run` fills the cores with "
            "stages side by side instead (docs/decisions.md #36)"
        ),
    )

    @model_validator(mode="after")
    def _ensemble_decides_at_half(self) -> TrainParams:
        # the members' mean is cut at 0.5 only where each member's threshold is folded into its head
        if self.members > 1 and not self.fold_threshold:
            raise ValueError(
                f"members: expected 1 unless train.fold_threshold is true (an ensemble decides at 0.5), "
                f"found {self.members} with fold_threshold false"
            )
        return self
