"""Declarative specs of artifacts: arrays with dims, dtype and units; ragged groups; required attrs."""

from __future__ import annotations

from pydantic import Field

from schemas.base import StrictModel


class ArraySpec(StrictModel):
    dims: tuple[str, ...]
    dtype: str = Field(description="numpy dtype name, e.g. float32")
    units: str = Field(description="SI unit, '1' for dimensionless, 'index' for integer labels")
    description: str = ""
    bounds: tuple[float, float] | None = Field(default=None, description="inclusive value range, checked on write")
    finite: bool = Field(default=False, description="refuse NaN and inf")


class RaggedSpec(StrictModel):
    """Flat `data` arrays whose leading axis is split per element of `over` by `offsets` (len = size(over) + 1)."""

    offsets: str
    over: str
    data: tuple[str, ...]


class ArtifactSpec(StrictModel):
    name: str
    version: int = Field(ge=1)
    description: str = ""
    arrays: dict[str, ArraySpec]
    sizes: dict[str, int] = Field(default_factory=dict, description="fixed dimension sizes")
    ragged: tuple[RaggedSpec, ...] = ()
    attrs: tuple[str, ...] = Field(default=(), description="required group attributes besides provenance")
    optional: tuple[str, ...] = Field(default=(), description="arrays that may be absent")


def offsets_dim(over: str) -> str:
    """Dimension name of an offsets array over `over`."""
    return f"{over}_offset"
