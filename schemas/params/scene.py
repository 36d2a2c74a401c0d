"""Params sections `scene` (pybullet scene, controller, randomization ranges) and `episodes` (what to run).

Mirrors physics.scene.SceneConfig / EpisodeRanges field by field (a test keeps them in step); ranges are
the paper's where it gives them (impedance gains, TacSL compliance).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from schemas.base import HoverRange, Range, StrictModel


class EpisodeRanges(StrictModel):
    kp_trans: Range(
        50.0, 5000.0, "N/m", (300.0, 800.0), "translational impedance stiffness (the paper's kp_min/kp_max)"
    )
    kp_rot: Range(1.0, 500.0, "N m/rad", (20.0, 60.0), "rotational impedance stiffness")
    pad_stiffness: Range(100.0, 20000.0, "N/m", (1400.0, 1500.0), "overall tangential pad stiffness (TacSL)")
    pad_damping: Range(0.0, 50.0, "N s/m", (1.5, 2.5), "overall pad damping (TacSL)")
    normal_ratio: Range(0.5, 20.0, "1", (3.0, 5.0), "per-marker k_n / k_t")
    preload: Range(0.1, 50.0, "N", (2.0, 5.0), "grip force per pad")
    grasp_offset: Range(-0.03, 0.03, "m", (-0.005, 0.005), "grasp shift along the tool axis")
    grasp_rotation: Range(-0.3, 0.3, "rad", (-0.05, 0.05), "grasp rotation, per rotation-vector component")
    centre_xy: Range(-0.3, 0.3, "m", (-0.05, 0.05), "stroke centre on the table")
    heading: Range(-math.pi, math.pi, "rad", (-math.pi, math.pi), "stroke heading about world z")
    peel_heading_jitter: Range(-0.5, 0.5, "rad", (-0.15, 0.15), "peeler heading off 'blade across the carrot'")
    tilt_scrape: Range(0.0, 1.2, "rad", (0.6, 0.9), "from vertical; below atan(mu) an edge-first blade wedges")
    tilt_draw: Range(0.0, 1.2, "rad", (0.15, 0.45))
    tilt_peel: Range(0.0, 1.2, "rad", (0.6, 0.9))
    press_depth: Range(0.0, 0.02, "m", (0.002, 0.006), "commanded interpenetration below touching")
    stroke_scrape: Range(0.0, 0.3, "m", (0.04, 0.08))
    stroke_draw: Range(0.0, 0.2, "m", (0.02, 0.04), "each arm of the cross")
    stroke_peel: Range(0.0, 0.3, "m", (0.04, 0.07))
    stroke_speed: Range(0.005, 0.5, "m/s", (0.03, 0.06))
    approach_height: Range(0.002, 0.2, "m", (0.015, 0.03))
    lift_height: Range(0.002, 0.2, "m", (0.02, 0.04))


class SceneParams(StrictModel):
    physics_hz: float = Field(240.0, ge=60.0, le=2000.0, description="physics rate (Hz)")
    record_hz: float = Field(30.0, ge=1.0, le=240.0, description="recording rate (Hz); divides physics_hz")
    substeps: int = Field(4, ge=1, le=32, description="pad-spring substeps per physics step (the paper uses 4)")
    gravity: float = Field(9.81, ge=0.0, le=20.0, description="m/s^2")
    friction: float = Field(0.5, ge=0.0, le=3.0, description="tool-environment Coulomb coefficient")
    spinning_friction: float = Field(1e-4, ge=0.0, le=0.01, description="m")
    rolling_friction: float = Field(1e-5, ge=0.0, le=0.01, description="m")
    restitution: float = Field(0.0, ge=0.0, le=1.0)
    solver_iterations: int = Field(50, ge=1, le=1000)
    collision_margin: float = Field(1e-4, ge=0.0, le=0.005, description="m")
    link_mass: float = Field(1e-6, ge=0.0, le=0.01, description="kg of each extra hull link")
    hand_mass: float = Field(1.0, ge=0.01, le=100.0, description="kg of the virtual hand")
    hand_inertia: float = Field(0.01, ge=1e-5, le=10.0, description="kg m^2")
    compensate_tool_weight: bool = Field(False, description="controller also cancels the tool's weight")
    damping_ratio: float = Field(1.0, ge=0.0, le=5.0, description="impedance damping ratio")
    coupling: Literal["implicit", "explicit"] = Field("implicit", description="pad-spring integration")
    contact_distance: float = Field(1e-4, ge=0.0, le=0.005, description="m: contact when the distance is at most this")
    settle_initial: bool = Field(True, description="start each episode at the static sag equilibrium")
    max_delta_translation: float = Field(0.02, ge=0.001, le=0.1, description="m; beyond it the episode is unstable")
    max_delta_rotation: float = Field(1.0, ge=0.01, le=3.0, description="rad")
    ranges: EpisodeRanges = EpisodeRanges()

    @model_validator(mode="after")
    def _rates(self) -> SceneParams:
        steps = self.physics_hz * self.substeps / self.record_hz
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(
                f"expected record_hz to divide physics_hz * substeps, found {self.physics_hz} * "
                f"{self.substeps} / {self.record_hz} = {steps:g} steps per frame"
            )
        return self


class EpisodesParams(StrictModel):
    per_tool: int = Field(2, ge=1, le=1000, description="episodes per tool")
    table_heights: tuple[float, ...] = Field(
        (0.0, 0.02, 0.04), min_length=1, description="training table-top heights (m)"
    )
    held_out_heights: tuple[float, ...] = Field((0.01, 0.03), description="heights kept for evaluation worlds (m)")
    scraper_hover: HoverRange | None = Field(
        None,
        description=(
            "range (m) of the sim scraper strokes' hover clearance, drawn per episode from a stream of its own: the "
            "stroke glides at it before and after its press, as a benchmark world's do (None: every stroke presses, "
            "the paper's episodes)"
        ),
    )
