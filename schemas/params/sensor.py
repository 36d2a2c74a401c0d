"""Params section `sensor`: the post-processing filters and the effects that are on (all off by default).

Effect params are validated against each effect's own bounded model when the stage starts
(physics.effects.resolve), before anything is written.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field, model_validator

from schemas.base import StrictModel


class FilterParams(StrictModel):
    spatial_sigma: float = Field(
        0.25, ge=0.0, le=5.0, description="Gaussian sigma over the marker grid, in markers; 0 = off"
    )
    savgol_window: int = Field(7, ge=0, le=101, description="Savitzky-Golay window in frames (odd); 0 = off")
    savgol_order: int = Field(1, ge=0, le=5, description="Savitzky-Golay polynomial order")
    phase_smoothing: bool = Field(True, description="linear ramps from the phase median over approach and lift")

    @model_validator(mode="after")
    def _savgol(self) -> FilterParams:
        if self.savgol_window and (self.savgol_window % 2 == 0 or self.savgol_order >= self.savgol_window):
            raise ValueError(
                f"expected an odd savgol_window > savgol_order, found window {self.savgol_window}, "
                f"order {self.savgol_order}"
            )
        return self


class EffectSpec(StrictModel):
    name: str = Field(description="effect name, see `scf effects list`")
    params: dict[str, Any] = Field(default_factory=dict, description="the effect's params; omitted ones take defaults")


class SensorParams(StrictModel):
    filters: FilterParams = FilterParams()
    effects: tuple[EffectSpec, ...] = Field(default=(), description="effects applied in order; none by default")
    plugins: tuple[str, ...] = Field(default=(), description="python modules defining extra effects")
