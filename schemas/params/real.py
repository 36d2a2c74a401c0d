"""Params sections `calibrate` and `label_real` (seed: real-world calibration and pseudo-GT)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import StrictModel


class CalibrateParams(StrictModel):
    force_only: bool = Field(
        True, description="fit the scale on the force rows only (torques of a hanging block are ~0)"
    )
    settle_fraction: float = Field(0.5, ge=0.0, le=0.95, description="skip this fraction of each hold before reading")


class LabelRealParams(StrictModel):
    eps: float = Field(0.005, ge=0.0005, le=0.05, description="candidate band above the table (m)")
    noise_frames: int = Field(10, ge=2, le=1000, description="pre-contact frames that set the contact gate")
    noise_k: float = Field(3.0, ge=0.5, le=20.0, description="gate = mean + k std of the pre-contact signal")
    gate: Literal["markers", "wrench"] = Field(
        "markers",
        description=(
            "the contact gate's signal: the mean marker displacement magnitude (the paper's) or the calibrated "
            "wrench's net force magnitude, each relative to the episode's first frame (docs/decisions.md #64)"
        ),
    )
    lam: float = Field(1e-3, ge=0.0, le=10.0, description="SOCP regularizer weight")
    socp_eps: float = Field(1e-3, ge=1e-9, le=1.0, description="epsilon in 1 / (c + eps)")
    cone_ratio: float = Field(2.0, ge=1.0, le=100.0, description="||f|| <= ratio f.n (2: a ~60 degree cone)")
    max_points: int = Field(64, ge=1, le=256, description="candidates per frame kept for the SOCP")
    frames_per_block: int = Field(256, ge=1, le=100000, description="frames per dask task")
    normal_only: bool = Field(
        True,
        description=(
            "keep the solved forces' component along the table's normal, as the sim labels and the oracle carry the "
            "contacts' normal forces only (false: the SOCP's friction too)"
        ),
    )
    spread: bool = Field(
        True,
        description=(
            "carry the SOCP's point forces to every tool point as the sim labels carry the contacts' (label_force's "
            "kernel, depth modulation and clipping; the solved net force kept)"
        ),
    )
