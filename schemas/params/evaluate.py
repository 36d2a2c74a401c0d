"""Params section `evaluate`: how many frames each split scores, and the bootstrap."""

from __future__ import annotations

from pydantic import Field

from schemas.base import StrictModel


class EvaluateParams(StrictModel):
    frames: int = Field(32, ge=1, le=1_000_000, description="frames scored per split (all if fewer)")
    bootstrap: int = Field(1000, ge=10, le=100_000, description="bootstrap draws over episodes")
    level: float = Field(0.95, ge=0.5, le=0.999, description="interval level")
    batch: int = Field(16, ge=1, le=4096)
