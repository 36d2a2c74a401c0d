"""`scf effects add / remove`: edit `sensor.effects` in params.yaml, keeping its comments and key order.

The file is edited round-trip (ruamel), validated as a whole before anything is written, then replaced
atomically: a bad value leaves the old file untouched.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq

from pipeline.errors import ParamsError, UserError

SIGNIFICANT = 6  # digits kept of a fitted value: far below what the fit can tell apart


def _yaml() -> YAML:
    y = YAML()  # round-trip: comments, order and flow styles survive
    y.indent(mapping=2, sequence=4, offset=2)
    y.preserve_quotes = True
    return y


def _load(path: Path) -> Any:
    if not path.is_file():
        raise UserError(f"{path}: no params file here (run from the project root, or pass --params)")
    return _yaml().load(path.read_text())


def _effects(doc: Any, path: Path) -> CommentedSeq:
    sensor = doc.get("sensor") if isinstance(doc, dict) else None
    if not isinstance(sensor, dict):
        raise ParamsError(f"{path}: sensor: expected a mapping with an `effects` list, found {type(sensor).__name__}")
    effects = sensor.get("effects")
    if effects is None:
        effects = sensor["effects"] = CommentedSeq()
    if not isinstance(effects, list):
        raise ParamsError(f"{path}: sensor.effects: expected a list, found {type(effects).__name__}")
    if not isinstance(effects, CommentedSeq):
        effects = sensor["effects"] = CommentedSeq(effects)
    return effects


def _write_validated(doc: Any, path: Path) -> None:
    """Validate the edited document as params, then replace the file atomically."""
    from pydantic import ValidationError

    from pipeline.files import write_atomic
    from pipeline.params import format_validation_error
    from schemas.params import Params

    buf = io.StringIO()
    _yaml().dump(doc, buf)
    text = buf.getvalue()
    try:
        Params.model_validate(YAML(typ="safe").load(text) or {})
    except ValidationError as exc:
        raise ParamsError(format_validation_error(exc, Params, str(path))) from None
    write_atomic(path, text)


def _rounded(params: dict[str, Any]) -> CommentedMap:
    m = CommentedMap((k, float(f"{v:.{SIGNIFICANT}g}") if isinstance(v, float) else v) for k, v in params.items())
    m.fa.set_flow_style()
    return m


def candidate_from(diagnosis: Path, name: str) -> dict[str, Any]:
    """The candidate `name` of a diagnose.json (its fitted params and verdict)."""
    if not diagnosis.is_file():
        raise UserError(f"{diagnosis}: no diagnosis here; run `scf run stage diagnose` first")
    try:
        doc = json.loads(diagnosis.read_text())
        found = {c["name"]: c for c in doc["candidates"]}
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise UserError(f"{diagnosis}: expected a diagnose.json with a `candidates` list, found {exc!r}") from None
    if name not in found:
        raise UserError(f"{diagnosis}: no candidate {name!r}; candidates: {', '.join(found) or '(none)'}")
    return found[name]


def near_miss_from(diagnosis: Path, name: str) -> dict[str, Any] | None:
    """The near-miss `name` of a diagnose.json (a candidate that lowers the final held-out error but missed a
    test), or None (not one, or a diagnosis written before near-misses were listed)."""
    misses = json.loads(diagnosis.read_text()).get("near_misses", [])
    return next((m for m in misses if isinstance(m, dict) and m.get("name") == name), None)


def order_from(diagnosis: Path) -> list[str]:
    """The diagnosed chain's order (diagnose.json `order`), or [] for a diagnosis written before it was kept."""
    order = json.loads(diagnosis.read_text()).get("order", [])
    return [str(n) for n in order] if isinstance(order, list) else []


def calibrated_params(name: str, params: dict[str, Any]) -> dict[str, Any]:
    """The params to switch on. Diagnose refits one global gain with every model, so a fitted camera `gain`
    carries an arbitrary overall scale; the rig's calibration (a hanging block: shear along the pads' e2, u_y)
    already sets that scale, so the added gain is normalized to a unit response on that axis (s_y cos θ = 1)."""
    if name != "gain":
        return params
    unit = float(params.get("s_y", 1.0)) * math.cos(float(params.get("theta", 0.0)))
    return {k: (float(v) / unit if k in ("s_x", "s_y", "s_z") else v) for k, v in params.items()}


def add_effect(
    path: Path, name: str, params: dict[str, Any], registry: dict[str, Any], order: list[str] | None = None
) -> str:
    """Put `name` with `params` in sensor.effects (or update it in place); 'added' or 'updated'.

    A new effect goes before the first effect already on that follows it in `order` (the diagnosed chain:
    gel effects do not commute), else at the end."""
    from physics.effects import EffectError, resolve

    try:
        resolve([{"name": name, "params": params}], registry, where=f"{path}: sensor.effects (new)")
    except EffectError as exc:
        raise ParamsError(str(exc)) from None
    doc = _load(path)
    effects = _effects(doc, path)
    entry = CommentedMap([("name", name), ("params", _rounded(params))])
    entry.fa.set_flow_style()
    at = next((i for i, e in enumerate(effects) if isinstance(e, dict) and e.get("name") == name), None)
    after = set(order[order.index(name) + 1 :]) if order and name in order else set()
    before = next((i for i, e in enumerate(effects) if isinstance(e, dict) and e.get("name") in after), None)
    if at is None and before is not None:
        effects.insert(before, entry)
    elif at is None:
        effects.append(entry)
    else:
        effects[at] = entry
    effects.fa.set_block_style()
    _write_validated(doc, path)
    return "added" if at is None else "updated"


def remedies_from(diagnosis: Path) -> dict[str, dict[str, Any]]:
    """diagnose.json's remedies for what no sensor effect models: {check: {dotted param: value}} ('rest',
    'in_hand_drift', 'geometry'), the checks with nothing to remedy left out."""
    if not diagnosis.is_file():
        raise UserError(f"{diagnosis}: no diagnosis here; run `scf run stage diagnose` first")
    doc = json.loads(diagnosis.read_text())
    return {
        k: dict(doc[k]["remedy"])
        for k in ("rest", "in_hand_drift", "geometry")
        if isinstance(doc.get(k), dict) and doc[k].get("remedy")
    }


def set_params(path: Path, values: dict[str, Any]) -> None:
    """Set dotted keys (`train.geometry.rotation_deg`) in the params file, comments kept, validated, atomic."""
    doc = _load(path)
    for dotted, value in values.items():
        node = doc
        *parents, leaf = dotted.split(".")
        for key in parents:
            if not isinstance(node.get(key), dict):
                node[key] = CommentedMap()
            node = node[key]
        node[leaf] = value
    _write_validated(doc, path)


def remove_effect(path: Path, name: str) -> None:
    doc = _load(path)
    effects = _effects(doc, path)
    names = [e.get("name") for e in effects if isinstance(e, dict)]
    if name not in names:
        raise UserError(f"{path}: sensor.effects has no {name!r}; it has: {', '.join(map(str, names)) or '(none)'}")
    del effects[names.index(name)]
    if not effects:
        effects.fa.set_flow_style()
    _write_validated(doc, path)
