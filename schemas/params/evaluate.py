"""Params section `evaluate`: how many frames each split scores, the bootstrap, and the near-surface band.

`near_surface_band` 5 mm: the rig's geometric tolerance the project already states, the pseudo-labeller's
candidate band (`label_real.eps`: a point within it of the measured table is one the geometry cannot rule out,
and the touch gate decides). It covers the benchmark world's measured spread of the true contact points' heights
above the measured table (3.7 mm, docs/paper-gap.md) and its diagnosed contact-gap spread (3.5 mm), a plane fit
to a depth image at half a metre (1–3 mm), and is 7x the default world's 0.71 mm, where the geometry errs
least. Fixed before any near-surface score was computed (docs/benchmark.md).
"""

from __future__ import annotations

from pydantic import Field

from schemas.base import StrictModel


class EvaluateParams(StrictModel):
    frames: int = Field(32, ge=1, le=1_000_000, description="frames scored per split (all if fewer)")
    bootstrap: int = Field(1000, ge=10, le=100_000, description="bootstrap draws over episodes")
    level: float = Field(0.95, ge=0.5, le=0.999, description="interval level")
    batch: int = Field(16, ge=1, le=4096)
    near_surface_band: float = Field(
        0.005,
        ge=0.0,
        le=0.05,
        description="a frame is near-surface when the lowest observed tool point is within this of the surface (m)",
    )
