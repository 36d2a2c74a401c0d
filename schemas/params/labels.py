"""Params sections `label_prob` and `label_force` (paper appendix: labeling)."""

from __future__ import annotations

from pydantic import Field

from schemas.base import StrictModel


class LabelProbParams(StrictModel):
    k: float = Field(1.7, ge=0.5, le=5.0, description="sharpness exponent of the probability falloff")
    half_gap: float = Field(0.005, ge=0.0005, le=0.05, description="gap (m) at which the probability is 0.5")
    frames_per_call: int = Field(4096, ge=1, le=1_000_000, description="frames per Open3D signed-distance call")
    touch_gate: bool = Field(
        False,
        description=(
            "label contact only in the frames where the tool touches (the environment carries more than 0.01 N), as "
            "the world oracle and the real pseudo-labels' tactile gate do; false: the paper's sim labels, by the gap "
            "alone"
        ),
    )


class LabelForceParams(StrictModel):
    lambda_dist: float = Field(50.0, ge=1.0, le=1000.0, description="kernel locality (1/m)")
    d_thresh: float = Field(-0.005, ge=-0.05, le=-0.0001, description="depth modulation threshold (m, negative: a gap)")
    percentile: float = Field(98.0, ge=50.0, le=100.0, description="per-frame magnitude clipping percentile")
    frames_per_call: int = Field(4096, ge=1, le=1_000_000, description="frames per signed-distance call")
