"""Strict, frozen pydantic base models and bounded field helpers."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field


class StrictModel(BaseModel):
    """Frozen, extra keys forbidden: a typo in params.yaml is an error, never a silent default."""

    model_config = ConfigDict(frozen=True, extra="forbid")


def _check_range(lo: float, hi: float, unit: str):
    def check(value: tuple[float, float]) -> tuple[float, float]:
        a, b = value
        if not (lo <= a <= b <= hi):
            raise ValueError(f"expected {lo} ≤ low ≤ high ≤ {hi} ({unit}), found [{a}, {b}]")
        return value

    return check


def Range(lo: float, hi: float, unit: str, default: tuple[float, float], description: str = "") -> Any:
    """A [low, high] interval param whose ends must lie within physical bounds [lo, hi]."""
    return Annotated[
        tuple[float, float],
        AfterValidator(_check_range(lo, hi, unit)),
        Field(default=default, description=f"{description} [{unit}], within [{lo}, {hi}]".strip()),
    ]
