"""The artifact store: zarr v3 groups validated against their schema, written atomically.

Layout rules: arrays chunked and sharded along their leading axis, `dimension_names` and `units` on
every array, one namespaced provenance key `scf` in the group attributes (no timestamps), ragged data
flat with offsets. A stage builds its outputs under `artifacts/.tmp-<stage>-<pid>-<rand>/` and
`commit` moves them into place, so a crash leaves the previous artifact (or none), never a partial one.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import uuid
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import dask.array as da
import numpy as np
import zarr

from pipeline.errors import AlignmentError, SchemaError
from schemas.artifacts import ArraySpec, ArtifactSpec

CHUNK_BYTES = 4 * 2**20  # inner chunks of ~4 MiB
SHARD_BYTES = 128 * 2**20  # shards of ~128 MiB
PROVENANCE_KEY = "scf"
TMP_PREFIX = ".tmp-"


# ---------------------------------------------------------------------------------------- layout
def chunk_rows(shape: Sequence[int], itemsize: int) -> tuple[int, int]:
    """(rows per inner chunk, rows per shard) along the leading axis; the shard is a chunk multiple."""
    n = int(shape[0]) if shape else 1
    row = itemsize * math.prod(shape[1:]) if len(shape) > 1 else itemsize
    chunk = max(1, min(max(n, 1), CHUNK_BYTES // max(row, 1)))
    per_shard = max(1, min(math.ceil(max(n, 1) / chunk), SHARD_BYTES // (chunk * max(row, 1))))
    return chunk, chunk * per_shard


def check_block_alignment(name: str, blocks: Sequence[int], shard: int) -> None:
    """Refuse dask blocks whose boundaries cut a shard: two tasks writing one shard lose data (zarr #3514)."""
    edges = np.cumsum(blocks)[:-1]
    bad = edges[edges % shard != 0]
    if bad.size:
        raise AlignmentError(
            f"array {name!r}: dask block boundaries {bad.tolist()[:5]} along axis 0 are not multiples of the "
            f"shard size {shard}; rechunk to the shard size before writing"
        )


# ---------------------------------------------------------------------------------------- validation
def _describe(arr_shape: tuple[int, ...], dtype: Any) -> str:
    return f"shape {arr_shape} dtype {np.dtype(dtype).name}"


def _check_array(where: str, spec: ArraySpec, shape: tuple[int, ...], dtype: Any, dims: Sequence[str] | None) -> None:
    if len(shape) != len(spec.dims):
        raise SchemaError(f"{where}: expected {len(spec.dims)} dims {spec.dims}, found {_describe(shape, dtype)}")
    if dims is not None and tuple(dims) != spec.dims:
        raise SchemaError(f"{where}: expected dimension_names {spec.dims}, found {tuple(dims)}")
    if np.dtype(dtype) != np.dtype(spec.dtype):
        raise SchemaError(f"{where}: expected dtype {spec.dtype}, found {np.dtype(dtype).name}")


def check_relations(spec: ArtifactSpec, shapes: Mapping[str, tuple[int, ...]], offsets: Mapping[str, np.ndarray]) -> None:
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
            raise SchemaError(f"{spec.name}.{rag.offsets}: expected length {rag.over}+1 = {n_over + 1}, found {len(off)}")
        if len(off) == 0 or off[0] != 0 or np.any(np.diff(off) < 0):
            raise SchemaError(f"{spec.name}.{rag.offsets}: expected non-decreasing offsets starting at 0")
        for data in rag.data:
            if data in shapes and shapes[data][0] != off[-1]:
                raise SchemaError(
                    f"{spec.name}.{data}: expected leading size {int(off[-1])} (= {rag.offsets}[-1]), found {shapes[data][0]}"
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


def _checked(values: np.ndarray, where: str, spec: ArraySpec) -> np.ndarray:
    out = _cast(where, spec, values)
    _check_bounds(where, spec, out)
    return out


def _check_bounds(where: str, spec: ArraySpec, values: np.ndarray) -> None:
    if values.size == 0:
        return
    if spec.finite and values.dtype.kind == "f" and not np.all(np.isfinite(values)):
        bad = np.argwhere(~np.isfinite(values))[0]
        raise SchemaError(f"{where}: expected finite values, found {values[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
    if spec.bounds is None:
        return
    lo, hi = spec.bounds
    vmin, vmax = np.nanmin(values), np.nanmax(values)
    if vmin < lo or vmax > hi:
        raise SchemaError(f"{where}: expected values within [{lo}, {hi}] {spec.units}, found [{vmin}, {vmax}]")


# ---------------------------------------------------------------------------------------- hashing
def content_hash(path: Path) -> str:
    """sha256 over the relative paths and bytes of every file of an artifact (file or directory)."""
    path = Path(path)
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        h.update(str(f.relative_to(path) if f != path else f.name).encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(2**20), b""):
                h.update(block)
    return "sha256:" + h.hexdigest()


# ---------------------------------------------------------------------------------------- writing
class ArtifactWriter:
    """Writes one artifact's arrays into a fresh zarr v3 group, checking each against the schema."""

    def __init__(self, path: Path, spec: ArtifactSpec) -> None:
        self.path = Path(path)
        self.spec = spec
        self.group = zarr.open_group(store=str(self.path), mode="w", zarr_format=3)
        self._shapes: dict[str, tuple[int, ...]] = {}
        self._offsets: dict[str, np.ndarray] = {}
        self._attrs: dict[str, Any] = {}

    def _spec(self, name: str) -> ArraySpec:
        if name not in self.spec.arrays:
            raise SchemaError(f"{self.spec.name}: array {name!r} is not in the schema (known: {', '.join(self.spec.arrays)})")
        return self.spec.arrays[name]

    def _create(self, name: str, shape: tuple[int, ...]) -> tuple[zarr.Array, int]:
        spec = self._spec(name)
        chunk, shard = chunk_rows(shape, np.dtype(spec.dtype).itemsize)
        rest = tuple(shape[1:])
        arr = self.group.create_array(
            name,
            shape=shape,
            dtype=spec.dtype,
            chunks=(chunk, *rest) if rest else (chunk,),
            shards=(shard, *rest) if rest else (shard,),
            dimension_names=spec.dims,
            attributes={"units": spec.units, "description": spec.description},
            fill_value=0,
        )
        return arr, shard

    def write(self, name: str, values: np.ndarray | da.Array) -> None:
        """Write a whole array (numpy, or dask whose blocks along axis 0 align with shards)."""
        spec = self._spec(name)
        where = f"{self.spec.name}.{name}"
        _check_array(where, spec, tuple(values.shape), spec.dtype, None)
        shape = tuple(int(s) for s in values.shape)
        if isinstance(values, da.Array):
            values = values.rechunk({i: -1 for i in range(1, values.ndim)})
            check_block_alignment(name, values.chunks[0], chunk_rows(shape, np.dtype(spec.dtype).itemsize)[1])
            arr, _ = self._create(name, shape)
            da.store(values.map_blocks(_checked, where=where, spec=spec, dtype=spec.dtype), arr, lock=False)
        else:
            values = _checked(np.asarray(values), where, spec)
            arr, _ = self._create(name, shape)
            if values.size:
                arr[...] = values
            if any(r.offsets == name for r in self.spec.ragged):
                self._offsets[name] = values.astype(np.int64)
        self._shapes[name] = shape

    def write_ragged(self, offsets: str, items: Mapping[str, Sequence[np.ndarray]]) -> None:
        """Concatenate per-element arrays into flat data arrays and write their shared offsets."""
        lengths = {name: [len(a) for a in seq] for name, seq in items.items()}
        first = next(iter(lengths.values()))
        if any(v != first for v in lengths.values()):
            raise SchemaError(f"{self.spec.name}.{offsets}: ragged arrays {list(items)} differ in element lengths")
        self.write(offsets, np.concatenate([[0], np.cumsum(first, dtype=np.int64)]).astype(np.int64))
        for name, seq in items.items():
            spec = self._spec(name)
            tail = tuple(self.spec.sizes.get(d, 0) for d in spec.dims[1:])
            data = np.concatenate(seq) if len(seq) else np.zeros((0, *tail), dtype=spec.dtype)
            self.write(name, data)

    def set_attrs(self, **attrs: Any) -> None:
        self._attrs.update(attrs)

    def finalize(self, provenance: Mapping[str, Any]) -> None:
        missing = [n for n in self.spec.arrays if n not in self._shapes and n not in self.spec.optional]
        if missing:
            raise SchemaError(f"{self.spec.name}: arrays missing from the output: {', '.join(missing)}")
        absent = [a for a in self.spec.attrs if a not in self._attrs]
        if absent:
            raise SchemaError(f"{self.spec.name}: attributes missing from the output: {', '.join(absent)}")
        check_relations(self.spec, self._shapes, self._offsets)
        self.group.attrs.update(_jsonable({**dict(sorted(self._attrs.items())), PROVENANCE_KEY: dict(provenance)}))


def _jsonable(obj: Any) -> Any:
    """Round-trip through JSON so tuples, numpy scalars and key order are stored canonically."""
    return json.loads(json.dumps(obj, sort_keys=True, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


# ---------------------------------------------------------------------------------------- reading
@dataclass
class Artifact:
    """A validated, opened artifact."""

    path: Path
    spec: ArtifactSpec
    group: zarr.Group
    _cache: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def attrs(self) -> dict[str, Any]:
        return dict(self.group.attrs)

    @property
    def provenance(self) -> dict[str, Any]:
        return dict(self.group.attrs.get(PROVENANCE_KEY, {}))

    def array(self, name: str) -> zarr.Array:
        return self.group[name]  # type: ignore[return-value]

    def numpy(self, name: str) -> np.ndarray:
        if name not in self._cache:
            self._cache[name] = self.array(name)[...]
        return self._cache[name]

    def dask(self, name: str) -> da.Array:
        return da.from_zarr(self.array(name))

    def ragged(self, offsets: str, name: str, index: int) -> np.ndarray:
        off = self.numpy(offsets)
        return self.array(name)[int(off[index]) : int(off[index + 1])]

    def __contains__(self, name: str) -> bool:
        return name in self.group


def open_artifact(path: Path | str, spec: ArtifactSpec) -> Artifact:
    """Open and validate an artifact against its schema (dims, dtypes, sizes, offsets)."""
    path = Path(path)
    if not (path / "zarr.json").is_file():
        raise SchemaError(f"{path}: not a zarr v3 group (missing zarr.json); has its stage run?")
    group = zarr.open_group(store=str(path), mode="r", zarr_format=3)
    meta = group.attrs.get(PROVENANCE_KEY, {}).get("schema", {})
    if meta and (meta.get("name"), meta.get("version")) != (spec.name, spec.version):
        raise SchemaError(f"{path}: expected schema {spec.name} v{spec.version}, found {meta.get('name')} v{meta.get('version')}")
    shapes: dict[str, tuple[int, ...]] = {}
    offsets: dict[str, np.ndarray] = {}
    ragged_offsets = {r.offsets for r in spec.ragged}
    for name, aspec in spec.arrays.items():
        if name not in group:
            if name in spec.optional:
                continue
            raise SchemaError(f"{path}: array {name!r} missing (schema {spec.name} v{spec.version})")
        arr = group[name]
        _check_array(f"{path}: {spec.name}.{name}", aspec, tuple(arr.shape), arr.dtype, arr.metadata.dimension_names)
        shapes[name] = tuple(arr.shape)
        if name in ragged_offsets:
            offsets[name] = arr[...]
    check_relations(spec, shapes, offsets)
    return Artifact(path=path, spec=spec, group=group)


# ---------------------------------------------------------------------------------------- atomic commit
def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class Staging:
    """A private staging dir for one stage run: outputs are built in `new/`, then swapped into place."""

    def __init__(self, root: Path, stage: str) -> None:
        self.root = Path(root)
        self.dir = self.root / f"{TMP_PREFIX}{stage}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        (self.dir / "new").mkdir(parents=True)
        self.targets: dict[str, Path] = {}

    def path_for(self, target: Path) -> Path:
        """Where to build `target` (a path relative to the repository root)."""
        key = f"{len(self.targets)}-{Path(target).name}"
        self.targets[key] = Path(target)
        _write_atomic(self.dir / "targets.json", json.dumps({k: str(v) for k, v in self.targets.items()}))
        return self.dir / "new" / key

    def commit(self) -> None:
        """Move every output into place as one unit: all old targets aside, all new ones in, then `done`.

        A run killed before `done` is rolled back by `recover` (every target back to its old version, or
        absent if it had none), so a stage's outputs never mix two runs.
        """
        old = self.dir / "old"
        old.mkdir(exist_ok=True)
        for key, target in self.targets.items():
            if not (self.dir / "new" / key).exists():
                raise RuntimeError(f"stage declared output {target} but did not write it")
        for key, target in self.targets.items():
            if target.exists() or target.is_symlink():
                os.replace(target, old / key)
        for key, target in self.targets.items():
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(self.dir / "new" / key, target)
        _write_atomic(self.dir / "done", "")
        self.discard()

    def discard(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)


def _rollback(tmp: Path) -> None:
    """Undo a commit cut short: each target returns to its old version, or goes if it had none."""
    targets_file = tmp / "targets.json"
    if not targets_file.is_file() or (tmp / "done").exists() or not (tmp / "old").exists():
        return  # never started committing (nothing touched), or finished
    for key, target in json.loads(targets_file.read_text()).items():
        target, saved = Path(target), tmp / "old" / key
        if saved.exists():
            if target.exists():
                shutil.rmtree(target) if target.is_dir() else target.unlink()
            os.replace(saved, target)
        elif not (tmp / "new" / key).exists() and target.exists():
            shutil.rmtree(target) if target.is_dir() else target.unlink()  # moved in by the cut commit


def recover(root: Path) -> None:
    """Clean staging dirs of dead runs, rolling back a commit that was cut short."""
    root = Path(root)
    if not root.is_dir():
        return
    for tmp in sorted(root.glob(f"{TMP_PREFIX}*")):
        try:
            pid = int(tmp.name[len(TMP_PREFIX) :].rsplit("-", 2)[-2])
        except (ValueError, IndexError):
            pid = -1
        if pid > 0 and _pid_alive(pid) and pid != os.getpid():
            continue
        _rollback(tmp)
        shutil.rmtree(tmp, ignore_errors=True)


def iter_arrays(group: zarr.Group) -> Iterator[tuple[str, zarr.Array]]:
    for name in sorted(group.array_keys()):
        yield name, group[name]  # type: ignore[misc]
