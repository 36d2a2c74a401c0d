"""Params section `fields`: the SCField export (stage `fields`, docs/fields-format.md)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import StrictModel
from schemas.variants import VARIANTS

Variant = Literal[VARIANTS]


class FieldsParams(StrictModel):
    variant: Variant = Field(
        "aligned",
        description=(
            "the trained model whose contact field is exported (DVC tracks every variant's model as a dependency)"
        ),
    )
    sim_episodes: int = Field(
        2,
        ge=0,
        le=100_000,
        description=(
            "sim test-split episodes exported, the first in episode order, whole (0: none); keeps the default run short"
        ),
    )
    frame_stride: int = Field(
        8,
        ge=1,
        le=100_000,
        description=(
            "every frame_stride-th frame of each exported episode, from its first (1: every frame); keeps the default "
            "run short"
        ),
    )
    batch: int = Field(16, ge=1, le=4096, description="frames per forward pass (evaluate's 16 gives its bytes)")
    threads: int = Field(1, ge=0, le=256, description="torch threads (0: torch's default)")
