"""Validation against an ArtifactSpec: dims and dtype, same-kind casts, value bounds, and the relations
between arrays (one size per shared dim, offsets monotone from 0 to the data length)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.errors import SchemaError
from schemas.artifacts import ArraySpec, ArtifactSpec


def _describe(arr_shape: tuple[int, ...], dtype: Any) -> str:
    return f"shape {arr_shape} dtype {np.dtype(dtype).name}"


def _check_array(
    where: str,
    spec: ArraySpec,
    shape: tuple[int, ...],
    dtype: Any,
    dims: Sequence[str] | None,
    require_dims: bool = False,
) -> None:
    if len(shape) != len(spec.dims):
        raise SchemaError(f"{where}: expected {len(spec.dims)} dims {spec.dims}, found {_describe(shape, dtype)}")
    if dims is None and require_dims:
        raise SchemaError(f"{where}: expected dimension_names {spec.dims}, found none")
    if dims is not None and tuple(dims) != spec.dims:
        raise SchemaError(f"{where}: expected dimension_names {spec.dims}, found {tuple(dims)}")
    if np.dtype(dtype) != np.dtype(spec.dtype):
        raise SchemaError(f"{where}: expected dtype {spec.dtype}, found {np.dtype(dtype).name}")


def check_relations(
    spec: ArtifactSpec, shapes: Mapping[str, tuple[int, ...]], offsets: Mapping[str, np.ndarray]
) -> None:
    """Shared dims have one size, fixed sizes hold, offsets are monotone from 0 to the data length."""
    sizes: dict[str, tuple[int, str]] = {d: (n, "schema") for d, n in spec.sizes.items()}
    for name, shape in sorted(shapes.items()):
        for dim, n in zip(spec.arrays[name].dims, shape, strict=True):
            if dim in sizes and sizes[dim][0] != n:
                raise SchemaError(
                    f"{spec.name}.{name}: dim {dim!r} expected size {sizes[dim][0]} (from {sizes[dim][1]}), found {n}"
                )
            sizes.setdefault(dim, (n, name))
    for rag in spec.ragged:
        if rag.offsets not in shapes:
            continue
        off = offsets[rag.offsets]
        n_over = sizes.get(rag.over, (len(off) - 1, ""))[0]
        if len(off) != n_over + 1:
            raise SchemaError(
                f"{spec.name}.{rag.offsets}: expected length {rag.over}+1 = {n_over + 1}, found {len(off)}"
            )
        if len(off) == 0 or off[0] != 0 or np.any(np.diff(off) < 0):
            raise SchemaError(f"{spec.name}.{rag.offsets}: expected non-decreasing offsets starting at 0")
        for data in rag.data:
            if data in shapes and shapes[data][0] != off[-1]:
                raise SchemaError(
                    f"{spec.name}.{data}: expected leading size {int(off[-1])} (= {rag.offsets}[-1]), "
                    f"found {shapes[data][0]}"
                )


def _cast(where: str, spec: ArraySpec, values: np.ndarray) -> np.ndarray:
    """Cast to the schema dtype within the same kind; integers must survive the cast exactly."""
    target = np.dtype(spec.dtype)
    if not np.can_cast(values.dtype, target, casting="same_kind"):
        raise SchemaError(f"{where}: expected dtype {spec.dtype}, found {values.dtype.name}")
    out = values.astype(target, copy=False)
    if target.kind in "iu" and not np.array_equal(out, values):
        raise SchemaError(f"{where}: values do not fit dtype {spec.dtype}")
    return out


def check_values(where: str, spec: ArraySpec, values: np.ndarray) -> None:
    """The value rules of an array spec (finite, bounds) on values read back, e.g. from an import."""
    _check_bounds(where, spec, values)


def _checked(values: np.ndarray, where: str, spec: ArraySpec) -> np.ndarray:
    out = _cast(where, spec, values)
    _check_bounds(where, spec, out)
    return out


def _check_bounds(where: str, spec: ArraySpec, values: np.ndarray) -> None:
    if values.size == 0:
        return
    if spec.finite and values.dtype.kind == "f" and not np.all(np.isfinite(values)):
        bad = np.argwhere(~np.isfinite(values))[0]
        raise SchemaError(
            f"{where}: expected finite values, found {values[tuple(bad)]} at index {tuple(int(i) for i in bad)}"
        )
    if spec.bounds is None:
        return
    lo, hi = spec.bounds
    vmin, vmax = np.nanmin(values), np.nanmax(values)
    if vmin < lo or vmax > hi:
        raise SchemaError(f"{where}: expected values within [{lo}, {hi}] {spec.units}, found [{vmin}, {vmax}]")
