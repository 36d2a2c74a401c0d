"""The model's sensor effects from params, shared by the stages that run the sensor (tactile, replay, diagnose).

Kept apart from stages/common.py so that the effect library is a dvc dependency of those stages only.
"""

from __future__ import annotations

from pathlib import Path

from physics.effects import Effect, EffectChain, EffectError, load_plugins, resolve
from physics.sensor import FilterConfig
from pipeline.errors import ParamsError
from schemas.base import config_from
from schemas.params import ReplayParams, SensorParams


def sensor_effects(s: SensorParams, params_path: Path) -> tuple[dict[str, type[Effect]], EffectChain]:
    """(the effect library with the params' plugins, the effects params.yaml turns on), exit 2 on bad values
    (naming the params file they came from)."""
    try:
        registry = load_plugins(s.plugins)
        return registry, resolve([e.model_dump() for e in s.effects], registry)
    except EffectError as exc:
        raise ParamsError(f"{params_path}: {exc}") from None


def resolve_effects(s: SensorParams, params_path: Path) -> EffectChain:
    """The effects params.yaml turns on, validated against their bounded models."""
    return sensor_effects(s, params_path)[1]


def replay_filters(s: SensorParams, replay: ReplayParams) -> FilterConfig:
    """The paper's filters only when asked (`replay.filters`): a rig's markers are raw, and diagnose compares
    measured with replayed like for like."""
    return config_from(FilterConfig, s.filters) if replay.filters else FilterConfig.off()
