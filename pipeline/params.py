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
            shown = repr(found)
            msg = f"{msg}, found {shown[:80]}{'...' if len(shown) > 80 else ''}"  # bounded: inputs can be huge
        lines.append(f"{source}: {path}: {msg}")
    if len(lines) > MAX_ERROR_LINES:
        lines = [*lines[:MAX_ERROR_LINES], f"{source}: ... and {len(lines) - MAX_ERROR_LINES} more problems"]
    return "\n".join(lines)


#: bounds on a params file before and after parsing: params.yaml is ~4 KB, 4 levels deep, without aliases
MAX_PARAMS_BYTES = 1 * 2**20
MAX_DEPTH = 32
MAX_NODES = 100_000  # values counted as expanded: a YAML alias bomb is small on disk and huge here
MAX_ERROR_LINES = 20


def _check_shape(data: Any, path: Path) -> None:
    """Refuse nesting deeper than MAX_DEPTH and more than MAX_NODES values once aliases are expanded.

    Iterative, and stops at the first limit: the walk itself must not be what a bomb blows up.
    """
    stack: list[tuple[Any, int, str]] = [(data, 0, "")]
    nodes = 0
    while stack:
        obj, depth, where = stack.pop()
        nodes += 1
        if nodes > MAX_NODES:
            raise ParamsError(
                f"{path}: expected at most {MAX_NODES} values (aliases expanded), found more (a YAML alias bomb?)"
            )
        if depth > MAX_DEPTH:
            raise ParamsError(
                f"{path}: {where.lstrip('.') or '(top)'}: expected nesting at most {MAX_DEPTH} deep, found deeper"
            )
        if isinstance(obj, dict):
            stack.extend((v, depth + 1, f"{where}.{k}") for k, v in obj.items())
        elif isinstance(obj, list):
            stack.extend((v, depth + 1, f"{where}[{i}]") for i, v in enumerate(obj))


def _check_flow_depth(text: str, path: Path) -> None:
    """Refuse [ { nesting deeper than MAX_DEPTH before parsing: the YAML composer recurses per level, and a
    few thousand brackets cost it seconds before its RecursionError (quoted strings and comments skipped)."""
    import re

    bare = re.sub(r'"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*', "", text)
    depth = 0
    for m in re.finditer(r"[\[\]{}]", bare):
        depth += 1 if m.group() in "[{" else -1
        if depth > MAX_DEPTH:
            line = bare.count("\n", 0, m.start()) + 1
            raise ParamsError(f"{path}: line {line}: expected nesting at most {MAX_DEPTH} deep, found deeper")


def read_yaml(path: Path) -> dict[str, Any]:
    """A params (or world) file as a mapping: size, encoding, syntax, depth and alias expansion bounded."""
    if not path.is_file():
        raise ParamsError(f"{path}: params file not found (run from the repository root or pass --params FILE)")
    size = path.stat().st_size
    if size > MAX_PARAMS_BYTES:
        raise ParamsError(
            f"{path}: expected a params file of at most {MAX_PARAMS_BYTES // 2**20} MiB, found {size} bytes"
        )
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParamsError(
            f"{path}: expected UTF-8 YAML text, found a byte 0x{raw[exc.start]:02x} at offset {exc.start} "
            "(a binary file?)"
        ) from None
    if "\x00" in text:
        raise ParamsError(
            f"{path}: expected YAML text, found a NUL byte at offset {text.index(chr(0))} (a binary file?)"
        )
    _check_flow_depth(text, path)
    try:
        data = YAML(typ="safe").load(text)
    except YAMLError as exc:
        first = " ".join(str(exc).split())
        raise ParamsError(f"{path}: not valid YAML: {first[:300]}") from None
    except RecursionError:
        raise ParamsError(f"{path}: expected nesting at most {MAX_DEPTH} deep, found too deep to parse") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParamsError(f"{path}: expected a mapping of params sections, found {type(data).__name__}")
    _check_shape(data, path)
    return data


def _strict(data: dict[str, Any], model: type[BaseModel], source: str) -> Any:
    """Validate in pydantic's strict JSON mode: `true` is no 1 and '4' no 4, while lists still fill tuples."""
    import json

    try:
        text = json.dumps(data, allow_nan=True)
    except (TypeError, ValueError) as exc:  # a YAML date, a set, ...: no params value has such a type
        raise ParamsError(
            f"{source}: expected numbers, strings, booleans, lists and mappings only, found {exc}"
        ) from None
    return model.model_validate_json(text, strict=True)


def validate_document(data: dict[str, Any], model: type[BaseModel], source: str) -> Any:
    """`model` from a parsed document, strictly; one line per problem (at most MAX_ERROR_LINES)."""
    try:
        return _strict(data, model, source)
    except ValidationError as exc:
        raise ParamsError(format_validation_error(exc, model, source)) from None


def load_params(path: Path | str = "params.yaml") -> Params:
    path = Path(path)
    shown = os.path.relpath(path) if path.is_absolute() else str(path)
    return validate_document(read_yaml(path), Params, shown)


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
