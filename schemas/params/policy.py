"""Params section `policy`: the closed-loop tasks, the expert's demonstrations and the diffusion policy (stages
`demos`, `train-policy@<variant>`; docs/policy.md).

The task constants (`scrape`) are physical and fixed before any policy is evaluated; docs/policy.md gives the
reasoning for each. The diffusion settings are the paper's appendix table ("Diffusion Policy Hyperparameters")
except the sizes, which the default config keeps small (params/policy.yaml holds the bench scale).
"""

from __future__ import annotations

from pydantic import Field

from schemas.base import StrictModel


class ScrapeParams(StrictModel):
    """Closed-loop scraping (physics.policy_env.scrape.ScrapeConfig takes its defaults from here)."""

    control_hz: float = Field(10.0, gt=0.0, le=240.0, description="commands per second (Hz); record_hz / control_hz whole")
    steps: int = Field(50, ge=1, le=10_000, description="control steps per trial")
    tilt: float = Field(0.75, ge=0.0, le=1.5, description="lean of the tool's long axis (rad), handle trailing")
    centre_jitter: float = Field(0.02, ge=0.0, le=0.2, description="uniform start offset in x and y (m)")
    start_clearance: float = Field(0.015, ge=0.0, le=0.1, description="the edge above the true table at the start (m)")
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
    descent: float = Field(0.04, gt=0.0, le=1.0, description="the expert's approach speed (m/s)")
    force_gain: float = Field(0.5, gt=0.0, le=2.0, description="the expert's integral gain (share of the error per step)")
    edge_stiffness: float = Field(80.0, gt=0.0, le=1e5, description=(
        "vertical stiffness at a leaning blade's edge held in the pads (N/m), the expert's model"))
    max_press_step: float = Field(0.003, gt=0.0, le=0.05, description="the expert's largest height correction a step (m)")
    overshoot: float = Field(0.012, ge=0.0, le=0.1, description="the expert drags the edge this far past the line (m)")
    lift: float = Field(0.02, ge=0.0, le=0.2, description="the expert's final lift (m)")


class DemosParams(StrictModel):
    seen_tools: int = Field(4, ge=1, le=1000, description=(
        "scrapers of tools.zarr the demonstrations use, the first in order (the seed: 4); the next are unseen"))
    episodes: int = Field(12, ge=1, le=100_000, description="demonstrations, round robin over the seen tools (the seed: 150)")
    table_heights: tuple[float, ...] = Field((0.0, 0.02, 0.04), min_length=1, description=(
        "table heights of the demonstrations (m), one drawn per trial (the seed: 3)"))
    solver_iterations: int = Field(20, ge=1, le=1000, description=(
        "pybullet solver iterations of a closed-loop trial (the world's scene otherwise; docs/policy.md)"))


class PolicyParams(StrictModel):
    scrape: ScrapeParams = ScrapeParams()
    demos: DemosParams = DemosParams()
