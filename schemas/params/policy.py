"""Params section `policy`: the closed-loop tasks, the expert's demonstrations and the diffusion policy (stages
`demos`, `train-policy@<variant>`; docs/policy.md).

The task constants (`scrape`, `draw`, `peel`) are physical and fixed before any policy is evaluated; docs/policy.md
gives the reasoning for each. The diffusion settings are the paper's appendix table ("Diffusion Policy Hyperparameters")
except the sizes, which the default config keeps small (params/policy.yaml holds the bench scale).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.base import StrictModel
from schemas.policy import POLICY_VARIANTS

POLICY_VARIANT = Literal[POLICY_VARIANTS]
POLICY_TASKS: tuple[str, ...] = ("scrape", "draw", "peel")  # the paper's Tables III, IV and V
POLICY_TASK = Literal["scrape", "draw", "peel"]
MIN_CLEARANCE = 0.005  # m, the start's least height above a table: the edge must start clear of it


class ScrapeParams(StrictModel):
    """Closed-loop scraping (physics.policy_env.scrape.ScrapeConfig takes its defaults from here)."""

    control_hz: float = Field(
        10.0, gt=0.0, le=240.0, description="commands per second (Hz); record_hz / control_hz whole"
    )
    steps: int = Field(40, ge=1, le=10_000, description="control steps per trial")
    tilt: float = Field(0.75, ge=0.0, le=1.5, description="lean of the tool's long axis (rad), handle trailing")
    centre_jitter: float = Field(0.02, ge=0.0, le=0.2, description="uniform start offset across the stroke (m)")
    start_height: float = Field(
        0.11,
        ge=0.0,
        le=0.5,
        description=(
            "the edge's height at the start, the same for every trial (m): the robot's home, above the highest table"
        ),
    )
    debris_rows: int = Field(2, ge=0, le=20, description="rows of debris across the stroke")
    debris_columns: int = Field(3, ge=1, le=20, description="columns of debris along the lane")
    debris_size: float = Field(0.008, gt=0.0, le=0.05, description="debris cube edge (m)")
    debris_mass: float = Field(0.0003, gt=0.0, le=0.1, description="mass of one debris cube (kg)")
    debris_friction: float = Field(0.4, ge=0.0, le=2.0, description="debris-table Coulomb coefficient")
    lane_width: float = Field(0.06, ge=0.0, le=0.3, description="from the first to the last debris column (m)")
    debris_ahead: float = Field(0.012, ge=0.0, le=0.2, description="first row's centre ahead of the starting edge (m)")
    row_spacing: float = Field(0.012, ge=0.0, le=0.1, description="between debris rows (m)")
    line: float = Field(0.06, gt=0.0, le=0.5, description="target line beyond the starting edge (m)")
    contact_force: float = Field(0.05, ge=0.0, le=10.0, description="table normal force that counts as contact (N)")
    contact_share: float = Field(0.9, ge=0.0, le=1.0, description="share of stroke frames in contact for success")
    grip_friction: float = Field(1.0, gt=0.0, le=3.0, description="gel-handle friction: slip beyond 2 mu preload")
    target_force: float = Field(1.0, gt=0.0, le=50.0, description="the expert's normal force (N)")
    speed: float = Field(0.04, gt=0.0, le=1.0, description="the expert's stroke speed (m/s)")
    descent: float = Field(0.06, gt=0.0, le=1.0, description="the expert's approach speed (m/s)")
    force_gain: float = Field(
        0.5, gt=0.0, le=2.0, description="the expert's integral gain (share of the error per step)"
    )
    edge_stiffness: float = Field(
        80.0,
        gt=0.0,
        le=1e5,
        description=("vertical stiffness at a leaning blade's edge held in the pads (N/m), the expert's model"),
    )
    max_press_step: float = Field(
        0.003, gt=0.0, le=0.05, description="the expert's largest height correction a step (m)"
    )
    overshoot: float = Field(0.012, ge=0.0, le=0.1, description="the expert drags the edge this far past the line (m)")
    lift: float = Field(0.02, ge=0.0, le=0.2, description="the expert's final lift (m)")


def _ordered(name: str, lo_hi: tuple[float, float]) -> None:
    if lo_hi[0] > lo_hi[1]:
        raise ValueError(f"{name}: expected (low, high) with low <= high, found {lo_hi}")


class DrawParams(StrictModel):
    """Closed-loop crayon drawing, Table IV (physics.policy_env.draw.DrawConfig takes its defaults from here)."""

    episodes: int = Field(8, ge=1, le=100_000, description="demonstrations of this task (the paper: 120)")
    control_hz: float = Field(
        10.0, gt=0.0, le=240.0, description="commands per second (Hz); record_hz / control_hz whole"
    )
    steps: int = Field(100, ge=1, le=10_000, description="control steps per trial")
    tilt: float = Field(0.3, ge=0.0, le=1.2, description="lean of the crayon's axis from vertical (rad), pen-like")
    start_height: float = Field(
        0.11, ge=0.0, le=0.5, description="the tip's height at the start, the same every trial (m): the robot's home"
    )
    arm: float = Field(0.03, gt=0.0, le=0.2, description="length of each arm of the cross (m)")
    contact_force: float = Field(0.05, ge=0.0, le=10.0, description="surface normal force that counts as contact (N)")
    band_low: float = Field(0.3, ge=0.0, le=50.0, description="the least normal force that leaves a visible trace (N)")
    band_high: float = Field(2.0, gt=0.0, le=50.0, description="the most normal force of a clean trace (N)")
    break_force: float = Field(3.5, gt=0.0, le=100.0, description="normal force that snaps the crayon: the trial ends")
    trace_radius: float = Field(
        0.002, gt=0.0, le=0.02, description="a path point counts as traced within this of the tip (m)"
    )
    path_spacing: float = Field(0.001, gt=0.0, le=0.01, description="spacing of the cross's path points (m)")
    success_consistency: float = Field(
        0.9, ge=0.0, le=1.0, description="the least consistency of a successful trial (with no snap or slip)"
    )
    grip_friction: float = Field(1.0, gt=0.0, le=3.0, description="gel-handle friction: slip beyond 2 mu preload")
    target_force: float = Field(1.0, gt=0.0, le=50.0, description="the expert's normal force (N)")
    speed: float = Field(0.03, gt=0.0, le=1.0, description="the expert's drawing speed (m/s)")
    travel_speed: float = Field(0.06, gt=0.0, le=1.0, description="the expert's speed between the arms (m/s)")
    descent: float = Field(0.06, gt=0.0, le=1.0, description="the expert's approach speed (m/s)")
    force_gain: float = Field(0.5, gt=0.0, le=2.0, description="the expert's integral gain (share of the error a step)")
    tip_stiffness: float = Field(
        300.0, gt=0.0, le=1e5, description="vertical stiffness at a held crayon's tip (N/m), the expert's model"
    )
    max_press_step: float = Field(
        0.002, gt=0.0, le=0.05, description="the expert's largest height correction a step (m)"
    )
    overshoot: float = Field(0.002, ge=0.0, le=0.05, description="the expert draws this far past an arm's end (m)")
    hop: float = Field(0.01, gt=0.0, le=0.1, description="the expert's lift between the arms (m)")
    turn_rate: float = Field(
        3.0, gt=0.0, le=20.0, description="the expert's wrist turn between the arms, about the vertical (rad/s)"
    )
    lift: float = Field(0.02, ge=0.0, le=0.2, description="the expert's final lift (m)")

    @model_validator(mode="after")
    def _band(self) -> DrawParams:
        if not self.contact_force <= self.band_low < self.band_high < self.break_force:
            raise ValueError(
                "policy.draw: expected contact_force <= band_low < band_high < break_force, found "
                f"{self.contact_force}, {self.band_low}, {self.band_high}, {self.break_force}"
            )
        if not self.band_low < self.target_force < self.band_high:
            raise ValueError(
                f"policy.draw.target_force: expected inside the band ({self.band_low}, {self.band_high}), "
                f"found {self.target_force}"
            )
        return self


class PeelParams(StrictModel):
    """Closed-loop peeling, Table V (physics.policy_env.peel.PeelConfig takes its defaults from here)."""

    episodes: int = Field(8, ge=1, le=100_000, description="demonstrations of this task (the paper: 60)")
    control_hz: float = Field(
        10.0, gt=0.0, le=240.0, description="commands per second (Hz); record_hz / control_hz whole"
    )
    steps: int = Field(56, ge=1, le=10_000, description="control steps per trial")
    tilt: float = Field(0.7, ge=0.0, le=1.5, description="lean of the peeler's axis (rad), handle trailing")
    start_height: float = Field(
        0.16, ge=0.0, le=0.5, description="the blade's height at the start, the same every trial (m): the robot's home"
    )
    carrot_radius: tuple[float, float] = Field(
        (0.012, 0.02), description="range of the carrot's radius at its thick end (m), uniform"
    )
    carrot_taper: tuple[float, float] = Field(
        (0.5, 0.8), description="range of the thin end's radius over the thick end's, uniform"
    )
    carrot_length: tuple[float, float] = Field((0.14, 0.2), description="range of the carrot's length (m), uniform")
    yaw_jitter: float = Field(0.15, ge=0.0, le=1.0, description="the carrot's axis off the stroke, uniform (rad)")
    offset_jitter: float = Field(
        0.01, ge=0.0, le=0.1, description="the carrot's axis across the stroke at the start, uniform (m)"
    )
    stroke: float = Field(0.06, gt=0.0, le=0.3, description="the stroke along the carrot from the start point (m)")
    start_along: float = Field(
        0.02, ge=0.0, le=0.2, description="the stroke's start beyond the thick end, along the carrot (m)"
    )
    contact_force: float = Field(0.05, ge=0.0, le=10.0, description="carrot normal force that counts as contact (N)")
    load_force: float = Field(0.5, gt=0.0, le=50.0, description="carrot normal force of a loaded (cutting) blade (N)")
    cut_in_time: float = Field(0.3, gt=0.0, le=10.0, description="loaded this long without a break is a cut-in (s)")
    success_share: float = Field(
        0.8, ge=0.0, le=1.0, description="a success peels at least this share of the stroke, with a cut-in, no slip"
    )
    grip_friction: float = Field(1.0, gt=0.0, le=3.0, description="gel-handle friction: slip beyond 2 mu preload")
    target_force: float = Field(1.5, gt=0.0, le=50.0, description="the expert's normal force on the carrot (N)")
    speed: float = Field(0.03, gt=0.0, le=1.0, description="the expert's stroke speed (m/s)")
    descent: float = Field(0.06, gt=0.0, le=1.0, description="the expert's approach speed (m/s)")
    force_gain: float = Field(0.5, gt=0.0, le=2.0, description="the expert's integral gain (share of the error a step)")
    blade_stiffness: float = Field(
        80.0, gt=0.0, le=1e5, description="vertical stiffness at a leaning peeler's blade in the pads (N/m), the model"
    )
    max_press_step: float = Field(
        0.003, gt=0.0, le=0.05, description="the expert's largest height correction a step (m)"
    )
    lift: float = Field(0.02, ge=0.0, le=0.2, description="the expert's final lift (m)")

    @model_validator(mode="after")
    def _ranges(self) -> PeelParams:
        for name in ("carrot_radius", "carrot_taper", "carrot_length"):
            _ordered(f"policy.peel.{name}", getattr(self, name))
        if self.carrot_radius[0] <= 0.0 or not 0.0 < self.carrot_taper[0] <= self.carrot_taper[1] <= 1.0:
            raise ValueError(
                "policy.peel: expected a positive carrot_radius and a carrot_taper in (0, 1], found "
                f"{self.carrot_radius}, {self.carrot_taper}"
            )
        if self.start_along + self.stroke > self.carrot_length[0]:
            raise ValueError(
                f"policy.peel: expected start_along + stroke ({self.start_along + self.stroke}) within the shortest "
                f"carrot ({self.carrot_length[0]})"
            )
        if not self.contact_force < self.load_force < self.target_force:
            raise ValueError(
                "policy.peel: expected contact_force < load_force < target_force, found "
                f"{self.contact_force}, {self.load_force}, {self.target_force}"
            )
        return self


class DemosParams(StrictModel):
    seen_tools: int = Field(
        4,
        ge=1,
        le=1000,
        description=(
            "scrapers of tools.zarr the demonstrations use, the first in order (the paper: 4); the next are unseen"
        ),
    )
    episodes: int = Field(
        12, ge=1, le=100_000, description="demonstrations, round robin over the seen tools (the paper: 150)"
    )
    table_heights: tuple[float, ...] = Field(
        (0.0, 0.025, 0.05, 0.075, 0.1),
        min_length=1,
        description=(
            "table heights of the demonstrations (m), each as often, in a drawn order (the paper: 3; docs/policy.md)"
        ),
    )
    solver_iterations: int = Field(
        10,
        ge=1,
        le=1000,
        description=("pybullet solver iterations of a closed-loop trial (the world's scene otherwise; docs/policy.md)"),
    )


class DiffusionParams(StrictModel):
    """The diffusion policy's schedule and optimisation (learning.policy.diffusion.DiffusionConfig)."""

    train_timesteps: int = Field(
        100, ge=2, le=10_000, description="DDPM diffusion steps in training (diffusion_policy: 100)"
    )
    inference_steps: int = Field(10, ge=1, le=10_000, description="DDIM denoising steps when acting")
    beta_schedule: str = Field("squaredcos_cap_v2", description="diffusers' beta schedule name")
    prediction_type: Literal["epsilon", "sample"] = Field(
        "sample",
        description=(
            "what the denoiser predicts: the clean chunk, or the noise (diffusion_policy's default; docs/policy.md)"
        ),
    )
    steps: int = Field(1000, ge=1, le=10_000_000, description="optimiser steps (the paper: 1000 epochs of batch 128)")
    batch: int = Field(16, ge=1, le=4096, description="samples per step (the paper: 128)")
    lr: float = Field(1e-3, gt=0.0, le=1.0, description="AdamW learning rate (the paper: 1e-4 over 58 000 steps)")
    weight_decay: float = Field(1e-6, ge=0.0, le=1.0, description="AdamW weight decay (the paper's)")
    warmup_steps: int = Field(50, ge=0, le=1_000_000, description="linear warm-up before the cosine (the paper: 500)")
    ema_power: float = Field(0.75, gt=0.0, le=1.0, description="EMA warm-up power (the paper's 0.75)")
    ema_max_decay: float = Field(0.9999, ge=0.0, le=1.0, description="the EMA decay's cap (diffusion_policy's)")


class NetworkParams(StrictModel):
    """The policy network (learning.policy.network.PolicyNetConfig); the horizons are the paper's."""

    n_obs: int = Field(3, ge=1, le=64, description="T_obs, observations the policy conditions on (the paper's 3)")
    horizon: int = Field(
        16, ge=4, le=256, description="T, actions predicted per chunk (the paper's 16; a multiple of 4)"
    )
    n_action: int = Field(8, ge=1, le=256, description="T_action, actions executed before replanning (the paper's 8)")
    encoder_dims: tuple[int, ...] = Field((32,), min_length=1, description="the point encoder's MLP widths")
    feature_dim: int = Field(32, ge=4, le=4096, description="the point encoder's output per observation")
    down_dims: tuple[int, ...] = Field(
        (32, 64), min_length=2, description=("the U-Net's channel widths per level (diffusion_policy: 256, 512, 1024)")
    )
    kernel: int = Field(5, ge=1, le=15, description="temporal convolution kernel (diffusion_policy's 5)")
    groups: int = Field(8, ge=1, le=64, description="GroupNorm groups (diffusion_policy's 8)")
    step_embed: int = Field(64, ge=4, le=4096, description="the diffusion step's embedding width")


class RolloutParams(StrictModel):
    """The closed-loop evaluation: the same initial states for every variant (paired), at heights the demos lack."""

    unseen_tools: int = Field(
        4, ge=0, le=1000, description=("scrapers of tools.zarr after the seen ones, never demonstrated (the paper: 4)")
    )
    table_heights: tuple[float, ...] = Field(
        (0.0125, 0.0375, 0.0625, 0.0875),
        min_length=1,
        description=(
            "table heights of the evaluation trials (m), unseen in the demos, each as often per split (the paper: 2)"
        ),
    )
    seen_trials: int = Field(4, ge=0, le=100_000, description="trials on seen tools (the paper: 16)")
    unseen_trials: int = Field(4, ge=0, le=100_000, description="trials on unseen tools (the paper: 16)")


class PolicyParams(StrictModel):
    tasks: tuple[POLICY_TASK, ...] = Field(
        ("scrape",),
        min_length=1,
        description=(
            "the tasks demonstrated and rolled out (scrape first; every variant trains a policy per task, rolled out "
            "beside the expert and the blind baseline)"
        ),
    )
    variants: tuple[POLICY_VARIANT, ...] = Field(
        ("scfields", "vision-only", "sim-only-cf"),
        min_length=1,
        description=(
            "the variants trained and rolled out; train-policy@<other> writes only a config.json saying it was not"
        ),
    )
    rollout: RolloutParams = RolloutParams()
    scrape: ScrapeParams = ScrapeParams()
    draw: DrawParams = DrawParams()
    peel: PeelParams = PeelParams()
    demos: DemosParams = DemosParams()
    diffusion: DiffusionParams = DiffusionParams()
    network: NetworkParams = NetworkParams()
    device: str = Field("cpu", description="torch device of training and acting (`--device cuda` sets it)")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="the policy's training seed (the weights and batches)")
    threads: int = Field(1, ge=0, le=256, description="torch CPU threads (0: torch's default)")

    @model_validator(mode="after")
    def _tables_below_the_start(self) -> PolicyParams:
        if self.tasks[0] != "scrape" or len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"policy.tasks: expected 'scrape' first and no task twice, found {list(self.tasks)}")
        top = max((*self.demos.table_heights, *self.rollout.table_heights))
        # a carrot lies on the table: the peeler must start clear of its thick end's top
        reach = {"scrape": top, "draw": top, "peel": top + 2.0 * self.peel.carrot_radius[1]}
        for task in self.tasks:
            start = getattr(self, task).start_height
            if reach[task] > start - MIN_CLEARANCE:
                raise ValueError(
                    f"expected every table of policy.demos and policy.rollout{' and its carrot' * (task == 'peel')} "
                    f"at least {MIN_CLEARANCE} m below policy.{task}.start_height ({start}), found one at "
                    f"{reach[task]}"
                )
        return self
