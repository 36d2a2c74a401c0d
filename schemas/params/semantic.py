"""Params section `semantic`: the part-segmentation network's training, augmentation and feature source.

Sized so the default config trains in well under 40 s on one core (docs/semantic.md has the measured figures);
params/paper.yaml holds the paper scale (300 tools).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.base import StrictModel


class FeaturesParams(StrictModel):
    source: Literal["xyz", "xyz+normals", "file"] = Field(
        "xyz",
        description=("per-point input features: xyz (coordinates), xyz+normals, or file (the user's own, from `path`)"),
    )
    path: str | None = Field(
        None,
        min_length=1,
        max_length=4096,
        description=(
            "source file: an .npz or a zarr group with arrays `sim` (tool, point, C) and `measured` "
            "(measured_tool, point, C), float; relative to the repository root"
        ),
    )

    @model_validator(mode="after")
    def _path_iff_file(self) -> FeaturesParams:
        if (self.source == "file") != (self.path is not None):
            raise ValueError(
                "path: expected a path exactly when source is file, found "
                f"source {self.source!r} with path {self.path!r}"
            )
        return self


class SemanticParams(StrictModel):
    steps: int = Field(400, ge=1, le=1_000_000, description="optimizer steps")
    batch: int = Field(8, ge=1, le=1024, description="tool clouds per step")
    lr: float = Field(3e-3, gt=0.0, le=1.0, description="AdamW learning rate")
    weight_decay: float = Field(1e-2, ge=0.0, le=1.0)
    noise: float = Field(
        3e-4,
        ge=0.0,
        le=0.01,
        description=("augmentation: Gaussian noise on every point (m); the default world observes tools with 0.3 mm"),
    )
    scale: float = Field(0.05, ge=0.0, le=0.5, description="augmentation: isotropic scale drawn in 1 ± scale")
    rotation_deg: float = Field(15.0, ge=0.0, le=180.0, description="augmentation: rotation about z (deg)")
    partial: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description=("augmentation: fraction of training clouds seen from one side (the points facing a random view)"),
    )
    flip: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description=(
            "augmentation: fraction of training clouds turned end over end (working end up): a tool not yet picked "
            "up is scanned either way up (stage crayon-side)"
        ),
    )
    held_out: float = Field(
        0.25,
        ge=0.0,
        le=0.9,
        description=("fraction of the sim tools of every category held out of training and scored"),
    )
    features: FeaturesParams = FeaturesParams()
    threads: int = Field(
        1, ge=0, le=256, description="torch CPU threads (0: torch's default); the bytes repeat at a given count"
    )
