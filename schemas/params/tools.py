"""Params section `tools`: how many tools, and the dimension ranges each category is drawn from."""

from __future__ import annotations

from pydantic import Field, model_validator

from schemas.base import Range, StrictModel


class ScraperDims(StrictModel):
    handle_length: Range(0.03, 0.3, "m", (0.08, 0.12))
    handle_width: Range(0.005, 0.05, "m", (0.012, 0.02))
    handle_thickness: Range(0.004, 0.03, "m", (0.008, 0.014))
    blade_width: Range(0.02, 0.2, "m", (0.04, 0.09))
    blade_height: Range(0.01, 0.15, "m", (0.03, 0.06))
    blade_thickness: Range(0.0005, 0.01, "m", (0.0015, 0.003))
    edge_height: Range(0.001, 0.01, "m", (0.003, 0.006))


class CrayonDims(StrictModel):
    body_length: Range(0.02, 0.2, "m", (0.06, 0.09))
    radius: Range(0.002, 0.015, "m", (0.004, 0.006))
    tip_length: Range(0.003, 0.03, "m", (0.008, 0.015))
    tip_radius_ratio: Range(0.05, 0.9, "1", (0.2, 0.4), "flat tip radius / body radius")
    tip_offset_ratio: Range(0.0, 0.8, "1", (0.0, 0.5), "tip apex offset from the axis / body radius")


class PeelerDims(StrictModel):
    handle_length: Range(0.03, 0.2, "m", (0.08, 0.11))
    handle_radius: Range(0.003, 0.02, "m", (0.006, 0.009))
    arm_length: Range(0.01, 0.08, "m", (0.025, 0.04))
    arm_spread: Range(5.0, 60.0, "deg", (20.0, 35.0), "half-angle between the arms")
    blade_height: Range(0.004, 0.03, "m", (0.008, 0.012))
    blade_thickness: Range(0.0005, 0.005, "m", (0.001, 0.002))


class Densities(StrictModel):
    scraper: float = Field(1800.0, ge=100.0, le=20000.0, description="kg/m^3")
    crayon: float = Field(1000.0, ge=100.0, le=20000.0, description="kg/m^3")
    peeler: float = Field(2200.0, ge=100.0, le=20000.0, description="kg/m^3")


class ToolsParams(StrictModel):
    per_category: int = Field(8, ge=1, le=1000, description="tool instances per category")
    points: int = Field(256, ge=16, le=4096, description="surface points per tool (farthest point sampling)")
    dense_samples: int = Field(8192, ge=1024, le=200000, description="dense surface sample FPS draws from")
    grasp_fraction: float = Field(0.6, ge=0.1, le=0.9, description="grasp point along the handle, from its low end")
    density: Densities = Densities()
    scraper: ScraperDims = ScraperDims()
    crayon: CrayonDims = CrayonDims()
    peeler: PeelerDims = PeelerDims()

    @model_validator(mode="after")
    def _enough_dense_samples(self) -> ToolsParams:
        if self.points > self.dense_samples:
            raise ValueError(
                f"expected points ≤ dense_samples, found points {self.points} > dense_samples {self.dense_samples}"
            )
        return self
