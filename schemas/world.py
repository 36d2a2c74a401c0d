"""A synthetic world (worlds/*.yaml): the simulator plus physics the model does not know.

A world stands in for a real rig: its own tool instances (the real split), its own episodes, hidden
sensor effects, a camera gain error, tracking noise and an observation model. It writes exactly what a
rig observes (schemas.measurement) plus the truth (oracle) that only evaluation reads.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator

from schemas.base import HoverRange, StrictModel
from schemas.params.scene import SceneParams
from schemas.params.sensor import EffectSpec
from schemas.params.tools import ToolsParams

Category = Literal["scraper", "crayon", "peeler"]
PadGain = Annotated[float, Field(ge=0.3, le=3.0)]
GravityDirection = tuple[float, float, float]


class WorldEpisodes(StrictModel):
    heights: tuple[float, ...] = Field(min_length=1, description="table-top heights (m); one episode set per height")
    per_height: int = Field(1, ge=1, le=100, description="episodes per tool and height")
    hover: HoverRange | None = Field(
        None,
        description="range (m) of each episode's hover clearance: the stroke glides at it before and after its "
        "press (scrape, peel; None: no hover)",
    )


class NoiseModel(StrictModel):
    sigma: float = Field(2e-5, ge=0.0, le=1e-3, description="marker tracking noise (m)")
    dropout: float = Field(0.01, ge=0.0, le=0.5, description="probability a marker repeats its last value")


class ObservationModel(StrictModel):
    tool_point_noise: float = Field(3e-4, ge=0.0, le=0.01, description="noise of the observed tool points (m)")
    table_height_error: float = Field(
        1e-3, ge=0.0, le=0.02, description="std of the per-episode table-height error (m)"
    )


class PoseErrorModel(StrictModel):
    """The recorded tool pose's error, in the gripper frame about the grasp centre (physics.rig)."""

    translation: float = Field(0.0, ge=0.0, le=0.01, description="std per axis of the per-episode offset (m)")
    rotation: float = Field(0.0, ge=0.0, le=0.2, description="std per axis of the per-episode offset (rad)")
    slip_translation: float = Field(0.0, ge=0.0, le=0.01, description="std per axis of the unrecorded slip rate (m/s)")
    slip_rotation: float = Field(0.0, ge=0.0, le=0.2, description="std per axis of the unrecorded slip rate (rad/s)")


class ScanModelParams(StrictModel):
    """How the rig scans each tool once (physics.rig.scan_tool)."""

    one_sided: bool = Field(False, description="keep the points whose normals face one camera")
    elevation: float = Field(
        0.5, ge=-1.5, le=1.5, description="the camera's elevation over the tool's cross-section plane (rad)"
    )
    finger_radius: float = Field(
        0.0, ge=0.0, le=0.05, description="points this close to the pads' centre line are occluded (m)"
    )
    dense: int = Field(20000, ge=1000, le=200000, description="surface samples the view is cut from")


class RigSensorModel(StrictModel):
    """Sensor errors no library effect models: one scalar calibration cannot remove them (physics.rig)."""

    pad_gain: tuple[PadGain, PadGain] = Field((1.0, 1.0), description="gain of each pad's camera")
    shading: float = Field(0.0, ge=0.0, le=0.9, description="relative gain loss at the pad's corners (vignetting)")
    depth_offset: float = Field(0.0, ge=-1e-3, le=1e-3, description="added to every marker's depth channel (m)")
    outlier_rate: float = Field(0.0, ge=0.0, le=0.2, description="probability a marker of a frame is mistracked")
    outlier_size: float = Field(0.0, ge=0.0, le=5e-3, description="std of a mistracked marker's jump (m)")


class RigModel(StrictModel):
    """Rig errors beyond the library effects; all off by default (docs/paper-gap.md)."""

    pose: PoseErrorModel = PoseErrorModel()
    scan: ScanModelParams = ScanModelParams()
    sensor: RigSensorModel = RigSensorModel()


class CalibrationProtocol(StrictModel):
    block_mass: float = Field(0.1, ge=0.01, le=5.0, description="reference block (kg)")
    block_half_gap: float = Field(0.01, ge=0.002, le=0.05, description="half the block's grasped width (m)")
    weights: tuple[float, ...] = Field((0.05, 0.1, 0.2, 0.5), min_length=2, description="masses placed in turn (kg)")
    frames_per_level: int = Field(45, ge=2, le=1000, description="frames held at each load")
    ramp_frames: int = Field(6, ge=1, le=100, description="frames to load or unload one weight")
    record_hz: float = Field(30.0, ge=1.0, le=240.0)
    orientations: tuple[GravityDirection, ...] = Field(
        ((0.0, 0.0, -1.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)),
        min_length=1,
        max_length=12,
        description=(
            "gravity's direction in the gripper frame G for each leg of the session (the gripper held fingers "
            "down, rolled, and with the grasp axis vertical): the loads must span x, y and z for a per-pad matrix"
        ),
    )

    @field_validator("orientations")
    @classmethod
    def _unit(cls, value: tuple[GravityDirection, ...]) -> tuple[GravityDirection, ...]:
        for i, v in enumerate(value):
            norm = math.sqrt(sum(c * c for c in v))
            if abs(norm - 1.0) > 1e-6:
                raise ValueError(f"orientations[{i}]: expected a unit vector, found {list(v)} (norm {norm:.4g})")
        return value


class SensorModel(StrictModel):
    """The rig's nominal linear sensor model: what it uses to turn markers into a wrench."""

    stiffness: float = Field(1450.0, ge=100.0, le=20000.0, description="overall tangential stiffness (N/m)")
    normal_ratio: float = Field(4.0, ge=0.5, le=20.0, description="per-marker k_n / k_t")


class WorldConfig(StrictModel):
    name: str
    seed: int = Field(ge=0, le=2**31 - 1)
    description: str = ""
    tools: dict[Category, int] = Field(description="tool instances per category (the real split)")
    tool_params: ToolsParams = ToolsParams()
    episodes: dict[Category, WorldEpisodes]
    hidden_effects: tuple[EffectSpec, ...] = Field(default=(), description="gel/camera effects of the world's sensor")
    gain_error: float = Field(1.0, ge=0.5, le=2.0, description="camera gain miscalibration on every channel")
    noise: NoiseModel = NoiseModel()
    observation: ObservationModel = ObservationModel()
    calibration: CalibrationProtocol = CalibrationProtocol()
    sensor_model: SensorModel = SensorModel()
    scene: SceneParams = SceneParams()
    rig: RigModel = RigModel()
