"""Params section `measure`: where the real measurements come from."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.base import StrictModel


class MeasureParams(StrictModel):
    source: Literal["world", "import"] = Field("world", description="a synthetic world, or a recording directory")
    world: str = Field("default", description="world name (worlds/NAME.yaml) or a path to a world YAML")
    path: str | None = Field(None, description="recording directory with measured.zarr and calibration.zarr (import)")
    world_seed: int | None = Field(
        None,
        ge=0,
        le=2**31 - 1,
        description=(
            "replaces the world's own seed: the same world drawn anew (its tools, episodes and noise), a development "
            "copy to choose settings on that no table reports (none: the world's seed)"
        ),
    )

    @model_validator(mode="after")
    def _path_for_import(self) -> MeasureParams:
        if self.source == "import" and not self.path:
            raise ValueError("expected measure.path (a recording directory) when source is import, found none")
        return self
