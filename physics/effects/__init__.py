"""Library of sensor-response effects: the built-ins, plugin loading, spec validation, description.

registry = load_plugins(params.sensor.plugins)          # BUILTIN + the plugins' effects
effects = resolve(params.sensor.effects, registry)      # [(Effect(), Params(...)), ...]
markers = physics.sensor.respond(state, effects, filters)
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import BaseModel, ValidationError

from physics.effects.base import (
    Applied,
    Effect,
    EffectChain,
    EffectError,
    EffectParams,
    expected_text,
    param,
    param_info,
    validate_effect_class,
)
from physics.effects.camera import Drift, Gain, Noise
from physics.effects.material import Hysteresis, Stiffening, Viscoelastic
from physics.effects.spatial import Coupling, Dilation, EdgeClamp, PartialSlip

__all__ = [
    "BUILTIN",
    "Applied",
    "Effect",
    "EffectChain",
    "EffectError",
    "EffectParams",
    "describe",
    "load_plugins",
    "param",
    "resolve",
]

#: the built-in effects, in docs/design.md 5.3's order
BUILTIN: dict[str, type[Effect]] = {
    cls.name: validate_effect_class(cls)
    for cls in (Stiffening, Viscoelastic, Hysteresis, PartialSlip, Coupling, Dilation, EdgeClamp, Gain, Drift, Noise)
}


def _effects_in(module: Any) -> list[type]:
    """Concrete Effect subclasses defined (not merely imported) in a module, in definition order."""
    return [
        obj
        for obj in vars(module).values()
        if inspect.isclass(obj)
        and issubclass(obj, Effect)
        and obj.__module__ == module.__name__
        and not inspect.isabstract(obj)
    ]


def load_plugins(modules: Sequence[str], where: str = "sensor.plugins") -> dict[str, type[Effect]]:
    """The registry BUILTIN + every effect defined in the named modules (imported by name from sys.path)."""
    registry = dict(BUILTIN)
    for i, mod_name in enumerate(modules):
        label = f"{where}[{i}] ({mod_name})"
        try:
            module = importlib.import_module(mod_name)
        except Exception as exc:  # a plugin's own import error is the user's to see, with where it came from
            raise EffectError(f"{label}: cannot import the module: {type(exc).__name__}: {exc}") from exc
        found = _effects_in(module)
        if not found:
            raise EffectError(f"{label}: the module defines no concrete Effect subclass")
        for cls in found:
            validate_effect_class(cls)
            if cls.name in registry:
                other = registry[cls.name]
                raise EffectError(
                    f"{label}: effect name {cls.name!r} of {cls.__qualname__} collides with "
                    f"{other.__module__}.{other.__qualname__}"
                )
            registry[cls.name] = cls
    return registry


def _found(value: Any) -> str:
    return repr(value) if isinstance(value, str) else str(value)


def _translate(err: Mapping[str, Any], params: type[BaseModel], label: str) -> str:
    """One line for one pydantic error: where, what was expected, what was found."""
    rows = {row["name"]: row for row in param_info(params)}
    fname = str(err["loc"][0]) if err["loc"] else "?"
    where = f"{label}.params.{fname}"
    if err["type"] == "extra_forbidden":
        known = ", ".join(rows) or "(none)"
        return f"{where}: unknown parameter, expected one of {known}, found {fname}={_found(err['input'])}"
    row = rows.get(fname)
    expected = expected_text(row) if row else err["msg"]
    if err["type"] == "missing":
        return f"{where}: required, expected {expected}, found nothing"
    if row and not err["type"].startswith(("greater_than", "less_than")) and row["lower"] is not None:
        expected = f"a {row['type']} with {expected}"  # wrong type: say the type as well as the range
    return f"{where}: expected {expected}, found {_found(err['input'])}"


def resolve(
    specs: Sequence[Mapping[str, Any]],
    registry: Mapping[str, type[Effect]] = BUILTIN,
    where: str = "sensor.effects",
) -> tuple[Applied, ...]:
    """Validate `[{name: ..., params: {...}}, ...]` into the chain of (effect, params) links, in order.

    Raises EffectError with one message naming the entry, the effect, the field, the expected range and
    the found value; unknown names list the known ones. `params` may be omitted (all defaults).
    """
    out: list[Applied] = []
    seen: set[str] = set()
    for i, spec in enumerate(specs):
        label = f"{where}[{i}]"
        if not isinstance(spec, Mapping):
            raise EffectError(f"{label}: expected a mapping {{name: ..., params: {{...}}}}, found {spec!r}")
        extra = sorted(set(spec) - {"name", "params"})
        if extra:
            raise EffectError(f"{label}: unknown key(s) {', '.join(map(str, extra))}, expected only name and params")
        name = spec.get("name")
        if name not in registry:
            raise EffectError(f"{label}: unknown effect {name!r}, known effects: {', '.join(registry)}")
        if name in seen:
            raise EffectError(f"{label} ({name}): listed twice; give each effect once")
        seen.add(name)
        cls = registry[name]
        label = f"{label} ({name})"
        raw = spec.get("params") or {}
        if not isinstance(raw, Mapping):
            raise EffectError(f"{label}.params: expected a mapping of parameter values, found {raw!r}")
        try:
            params = cls.Params.model_validate(dict(raw))
        except ValidationError as exc:
            lines = [_translate(e, cls.Params, label) for e in exc.errors()]
            raise EffectError("\n".join(lines)) from None
        out.append(Applied(cls(), params))
    return tuple(out)


def describe(registry: Mapping[str, type[Effect]] = BUILTIN) -> list[dict[str, Any]]:
    """JSON-ready description of each effect (for `scf effects list --json`), in registry order."""
    return [
        {
            "name": cls.name,
            "level": cls.level,
            "signature": cls.signature,
            "covariates": list(cls.covariates),
            "summary": (inspect.getdoc(cls) or "").split("\n", 1)[0],
            "params": [
                {k: row[k] for k in ("name", "default", "lower", "upper", "unit", "description")}
                for row in param_info(cls.Params)
            ],
        }
        for cls in registry.values()
    ]
