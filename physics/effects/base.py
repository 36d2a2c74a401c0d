"""The interface of a sensor-response effect, and how to write one.

An effect is one physical term of the tactile response (docs/design.md 5.3): a class with a kebab-case `name`,
a `level` ("gel" or "camera"), a one-line `signature` (which covariate its residual follows), the
`covariates` it is binned by (names from `physics.sensor_state.COVARIATE_NAMES`), a pydantic `Params` model
whose fields carry physical bounds, and a pure `apply(field, state, params)`.

Writing a plugin (a module importable by name, i.e. on sys.path, e.g. `my_effects.py`)::

    import numpy as np
    from physics.effects.base import Effect, EffectParams, param

    class Creep(Effect):
        '''Slow creep of the shear: u <- u * (1 + k * t), t the episode time.'''

        name = "creep"
        level = "gel"
        signature = "shear residual grows linearly with time in the episode"
        covariates = ("time_since_change",)

        class Params(EffectParams):
            k: float = param(0.01, 0.0, 1.0, "1/s", "creep rate")

        def apply(self, field, state, params):
            out = field.copy()                      # never modify the input
            out[..., :2] *= 1.0 + params.k * state.t[:, None, None, None]
            return out

then name the module and switch the effect on in params.yaml::

    sensor:
      plugins: [my_effects]
      effects:
        - {name: creep, params: {k: 0.02}}

`physics.effects.load_plugins` imports the module and registers every concrete Effect subclass defined
in it (a name that collides with another effect is an error); `resolve` validates the params.
`field` is the marker field (T, 2, 63, 3) = (u_x, u_y, e) in m; `state` is a `physics.sensor_state.SensorState`.
"""

from __future__ import annotations

import inspect
import re
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar, Literal, NamedTuple, TypeAlias

import annotated_types as at
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from physics.sensor_state import COVARIATE_NAMES, SensorState

LEVELS = ("gel", "camera")
_KEBAB = re.compile(r"^[a-z][a-z0-9]*(-[a-z0-9]+)*$")
_UNIT_SUFFIX = re.compile(r"[\[(]([^\[\]()]+)[\])]\s*$")


class EffectError(ValueError):
    """A bad effect spec, params value or plugin; the message names what, where and why."""


class EffectParams(BaseModel):
    """Base of every effect's Params: immutable, unknown keys rejected."""

    model_config = ConfigDict(frozen=True, extra="forbid")


def param(default: float, lower: float | None, upper: float | None, unit: str, description: str) -> Any:
    """A bounded parameter field: lower <= value <= upper, with its unit (use "1" for dimensionless)."""
    shown = description if unit in ("", "1") else f"{description} ({unit})"
    return Field(
        default,
        ge=lower,
        le=upper,
        description=shown,
        json_schema_extra={"unit": unit},
    )


class Effect(ABC):
    """One term of the sensor response.

    level "gel": physics of the elastomer. It acts on the displacement field between the base linear model
    and the post-processing filters, because those filters emulate the elastomer's own diffusion and the
    smoothing of solver jitter: a gel effect is part of what the gel does before anything looks at it.
    level "camera": gain, drift, noise of the camera and marker tracking. They act after the filters, on the
    field as the camera sees it: tracking noise and dropouts are not smoothed by the gel's diffusion, so
    `noise.sigma` is the measurement floor itself, and a calibration gain or drift scales what is observed.
    """

    name: ClassVar[str]
    level: ClassVar[Literal["gel", "camera"]]
    signature: ClassVar[str]
    covariates: ClassVar[tuple[str, ...]]
    Params: ClassVar[type[BaseModel]]
    #: params that multiply the output's (x, y, z) channels when the effect acts last (a camera gain):
    #: diagnose solves them by least squares for each value of the others instead of searching them
    channel_scales: ClassVar[tuple[str, ...]] = ()

    @abstractmethod
    def apply(self, field: np.ndarray, state: SensorState, params: Any) -> np.ndarray:
        """New marker field (T, 2, 63, 3) from `field`; must not modify `field` or `state`."""

    def __repr__(self) -> str:
        return f"<effect {self.name}>"


def validate_effect_class(cls: type) -> type[Effect]:
    """Check that a class is a usable concrete effect; raise EffectError saying what is wrong."""
    where = f"effect class {cls.__module__}.{cls.__qualname__}"
    if not (inspect.isclass(cls) and issubclass(cls, Effect)) or inspect.isabstract(cls):
        raise EffectError(f"{where}: expected a concrete subclass of Effect (with apply)")
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not _KEBAB.match(name):
        raise EffectError(f"{where}: name must be a kebab-case string like 'partial-slip', found {name!r}")
    if getattr(cls, "level", None) not in LEVELS:
        raise EffectError(f"{where} ({name}): level must be one of {LEVELS}, found {getattr(cls, 'level', None)!r}")
    sig = getattr(cls, "signature", None)
    if not isinstance(sig, str) or not sig.strip() or "\n" in sig:
        raise EffectError(f"{where} ({name}): signature must be one non-empty line, found {sig!r}")
    cov = getattr(cls, "covariates", None)
    if not isinstance(cov, tuple) or any(c not in COVARIATE_NAMES for c in cov):
        raise EffectError(f"{where} ({name}): covariates must be a tuple of {COVARIATE_NAMES}, found {cov!r}")
    params = getattr(cls, "Params", None)
    if not (inspect.isclass(params) and issubclass(params, BaseModel)):
        raise EffectError(f"{where} ({name}): Params must be a pydantic BaseModel subclass, found {params!r}")
    scales = getattr(cls, "channel_scales", ())
    if scales and (cls.level != "camera" or len(scales) != 3 or any(n not in params.model_fields for n in scales)):
        raise EffectError(
            f"{where} ({name}): channel_scales must name 3 Params fields (x, y, z) of a camera-level "
            f"effect, found {scales!r} on level {cls.level!r}"
        )
    cfg = params.model_config
    if not cfg.get("frozen") or cfg.get("extra") != "forbid":
        raise EffectError(f"{where} ({name}): Params must be frozen with extra='forbid' (subclass EffectParams)")
    return cls


def _bounds(metadata: list[Any]) -> tuple[float | None, bool, float | None, bool]:
    """(lower, lower_strict, upper, upper_strict) from a field's annotated-types metadata."""
    lo = hi = None
    lo_strict = hi_strict = False
    for m in metadata:
        if isinstance(m, at.Ge):
            lo, lo_strict = m.ge, False
        elif isinstance(m, at.Gt):
            lo, lo_strict = m.gt, True
        elif isinstance(m, at.Le):
            hi, hi_strict = m.le, False
        elif isinstance(m, at.Lt):
            hi, hi_strict = m.lt, True
        elif isinstance(m, at.Interval):
            for attr, strict in (("ge", False), ("gt", True)):
                if getattr(m, attr) is not None:
                    lo, lo_strict = getattr(m, attr), strict
            for attr, strict in (("le", False), ("lt", True)):
                if getattr(m, attr) is not None:
                    hi, hi_strict = getattr(m, attr), strict
    return lo, lo_strict, hi, hi_strict


def _unit(info: Any) -> str:
    extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
    if "unit" in extra:
        return str(extra["unit"])
    m = _UNIT_SUFFIX.search(info.description or "")
    return m.group(1) if m else ""


def param_info(params: type[BaseModel]) -> list[dict[str, Any]]:
    """One dict per field: name, default, lower, upper (None when unbounded), unit, description, type."""
    rows = []
    for fname, info in params.model_fields.items():
        lo, lo_strict, hi, hi_strict = _bounds(info.metadata)
        default = None if info.is_required() else info.get_default(call_default_factory=True)
        rows.append(
            {
                "name": fname,
                "default": default,
                "lower": lo,
                "upper": hi,
                "lower_strict": lo_strict,
                "upper_strict": hi_strict,
                "unit": _unit(info),
                "description": info.description or "",
                "type": getattr(info.annotation, "__name__", str(info.annotation)),
            }
        )
    return rows


def _fmt(x: Any) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def expected_text(row: dict[str, Any]) -> str:
    """'0.001 ≤ value ≤ 10 (s)' for a param_info row; the type when unbounded."""
    parts = []
    if row["lower"] is not None:
        parts.append(f"{_fmt(row['lower'])} {'<' if row['lower_strict'] else '≤'}")
    parts.append("value")
    if row["upper"] is not None:
        parts.append(f"{'<' if row['upper_strict'] else '≤'} {_fmt(row['upper'])}")
    text = " ".join(parts) if len(parts) > 1 else f"a {row['type']}"
    return f"{text} ({row['unit']})" if row["unit"] not in ("", "1") else text


class Applied(NamedTuple):
    """One link of an effect chain: an effect with its validated params (unpacks as `effect, params`)."""

    effect: Effect
    params: BaseModel


#: the effects a sensor applies, in order: what `physics.effects.resolve` returns and `physics.sensor.respond`
#: takes (the gel's effects act before the filters, the camera's after, each level in chain order)
EffectChain: TypeAlias = Sequence[Applied]
