"""Loading params.yaml into the strict Params model, with messages that name the key path and the range."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo
from ruamel.yaml import YAML, YAMLError

from pipeline.errors import ParamsError
from schemas.params import Params


def _field_at(model: type[BaseModel], loc: tuple[Any, ...]) -> tuple[type[BaseModel] | None, FieldInfo | None]:
    """Walk the model along an error location; return the enclosing model and the field there."""
    field: FieldInfo | None = None
    for key in loc:
        if model is None or not isinstance(key, str) or key not in model.model_fields:
            return model, None
        field = model.model_fields[key]
        ann = field.annotation
        model = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return model, field


def _bound(field: FieldInfo, *names: str) -> Any:
    return next((v for m in field.metadata for n in names if (v := getattr(m, n, None)) is not None), None)


def _bounds(field: FieldInfo) -> str | None:
    lo, hi = _bound(field, "ge", "gt"), _bound(field, "le", "lt")
    if lo is None and hi is None:
        return None
    return f"{'-inf' if lo is None else lo} ≤ value ≤ {'inf' if hi is None else hi}"


def format_validation_error(err: ValidationError, model: type[BaseModel], source: str, prefix: str = "") -> str:
    """One line per problem: `<source>: <key.path>: expected <...>, found <...>`."""
    lines = []
    for e in err.errors():
        loc = tuple(e["loc"])
        path = prefix + ".".join(str(k) if isinstance(k, str) else f"[{k}]" for k in loc).replace(".[", "[")
        found = e.get("input")
        if e["type"] == "extra_forbidden":
            parent, _ = _field_at(model, loc[:-1])
            allowed = ", ".join(parent.model_fields) if parent is not None else "?"
            lines.append(f"{source}: {path}: unknown key (allowed here: {allowed})")
            continue
        _, field = _field_at(model, loc)
        rng = _bounds(field) if field is not None else None
        msg = e["msg"].removeprefix("Value error, ")
        if rng is not None and e["type"] in {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}:
            msg = f"expected {rng}" + (f" ({field.description})" if field.description else "")
        if "found" not in msg:
            msg = f"{msg}, found {found!r}"
        lines.append(f"{source}: {path}: {msg}")
    return "\n".join(lines)


def read_yaml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ParamsError(f"{path}: params file not found (run from the repository root or pass --params FILE)")
    try:
        data = YAML(typ="safe").load(path.read_text())
    except YAMLError as exc:
        raise ParamsError(f"{path}: not valid YAML: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParamsError(f"{path}: expected a mapping of params sections, found {type(data).__name__}")
    return data


def load_params(path: Path | str = "params.yaml") -> Params:
    path = Path(path)
    shown = os.path.relpath(path) if path.is_absolute() else str(path)
    try:
        return Params.model_validate(read_yaml(path))
    except ValidationError as exc:
        raise ParamsError(format_validation_error(exc, Params, shown)) from None


PARAMS_HEADER = (
    "# Default (small) configuration: runs end to end on a 2-core laptop in minutes.\n"
    "# Every value is spelled out; bounds and units are in schemas/params/ (`scf params check` validates).\n"
)


def defaults_yaml(header: str = "") -> str:
    """params.yaml with every section at its defaults, every value spelled out (lists in flow style)."""
    return params_yaml(Params().model_dump(mode="json"), header)


def params_yaml(doc: dict[str, Any], header: str = "") -> str:
    """A params document as YAML in the house style (lists of scalars in flow style)."""
    import io

    from ruamel.yaml.comments import CommentedSeq

    def flow(obj: Any) -> Any:
        if isinstance(obj, dict):
            return {k: flow(v) for k, v in obj.items()}
        if isinstance(obj, list):
            seq = CommentedSeq([flow(v) for v in obj])
            if all(not isinstance(v, dict) for v in obj):
                seq.fa.set_flow_style()
            return seq
        return obj

    yaml = YAML()
    yaml.indent(mapping=2, sequence=4, offset=2)
    buf = io.StringIO()
    yaml.dump(flow(doc), buf)
    return header + buf.getvalue()
