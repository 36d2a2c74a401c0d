"""Strict, frozen pydantic base models, bounded field helpers, and the one adapter from a params section to a
domain config."""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any, TypeVar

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


def _hover_ordered(value: tuple[float, float]) -> tuple[float, float]:
    if value[0] > value[1]:
        raise ValueError(f"hover must be (low, high) with low <= high, got {value}")
    return value


#: a stroke's hover clearance range (m): each episode draws its glide clearance from it (physics.tasks)
HoverRange = Annotated[
    tuple[Annotated[float, Field(gt=0.0, le=0.02)], Annotated[float, Field(gt=0.0, le=0.02)]],
    AfterValidator(_hover_ordered),
]

T = TypeVar("T")


def config_from(cls: type[T], *sections: BaseModel, **given: Any) -> T:
    """The domain config `cls` (a dataclass) from params sections whose fields carry its field names: each
    field from `given`, else from the first section that has it, else cls's own default (which the domain
    takes from the section's default, so it is stated once). The one way a value crosses from params into
    the domain: no renames at the boundary, and a name in `given` that cls lacks is refused. Section fields
    cls has no use for (a stage's own knobs, e.g. frames_per_block) stay behind."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(given) - names)
    if unknown:
        raise TypeError(f"{cls.__name__} has no field {', '.join(unknown)}")
    values = dict(given)
    for section in sections:
        for name in type(section).model_fields:
            if name in names and name not in values:
                values[name] = getattr(section, name)
    return cls(**values)


def any_positive(sizes: Any) -> bool:
    """Whether any field of a dataclass of error sizes or augmentation ranges (0 is off) is switched on."""
    return any(v > 0 for v in dataclasses.astuple(sizes))
