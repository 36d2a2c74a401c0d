"""The model's sensor effects from params, shared by the stages that run the sensor (tactile, replay).

Kept apart from stages/common.py so that the effect library is a dvc dependency of those stages only.
"""

from __future__ import annotations

from physics.effects import EffectError, load_plugins, resolve
from pipeline.context import StageContext
from pipeline.errors import ParamsError


def resolve_effects(ctx: StageContext) -> list:
    """The effects params.yaml turns on, validated against their bounded models (exit 2 on bad values)."""
    s = ctx.params.sensor
    try:
        registry = load_plugins(s.plugins)
        return resolve([e.model_dump() for e in s.effects], registry)
    except EffectError as exc:
        raise ParamsError(f"{ctx.params_path}: {exc}") from None
