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
import tempfile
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


def _check_array(where: str, spec: ArraySpec, shape: tuple[int, ...], dtype: Any, dims: Sequence[str] | None,
                 require_dims: bool = False) -> None:
    if len(shape) != len(spec.dims):
        raise SchemaError(f"{where}: expected {len(spec.dims)} dims {spec.dims}, found {_describe(shape, dtype)}")
    if dims is None and require_dims:
        raise SchemaError(f"{where}: expected dimension_names {spec.dims}, found none")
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
        self._appenders: dict[str, RowAppender] = {}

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
        if name in self._appenders:
            raise SchemaError(f"{where}: written twice (an appender is open for it)")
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

    def appender(self, name: str, rows: int | None = None) -> RowAppender:
        """An array written block by block in row order, so a stage never holds the whole of it.

        rows known: the array is created with its final layout and every full inner chunk is written as soon
        as it is buffered (memory: one chunk). rows None (a length only known at the end, e.g. contacts):
        blocks are spooled raw next to the artifact and copied in, chunk by chunk, at `close`. Either way the
        array gets the same layout and bytes as `write` of the concatenation.
        """
        if name in self._appenders or name in self._shapes:
            raise SchemaError(f"{self.spec.name}.{name}: written twice")
        app = RowAppender(self, name, rows)
        self._appenders[name] = app
        return app

    def set_attrs(self, **attrs: Any) -> None:
        self._attrs.update(attrs)

    def finalize(self, provenance: Mapping[str, Any]) -> None:
        for app in list(self._appenders.values()):
            app.close()
        missing = [n for n in self.spec.arrays if n not in self._shapes and n not in self.spec.optional]
        if missing:
            raise SchemaError(f"{self.spec.name}: arrays missing from the output: {', '.join(missing)}")
        absent = [a for a in self.spec.attrs if a not in self._attrs]
        if absent:
            raise SchemaError(f"{self.spec.name}: attributes missing from the output: {', '.join(absent)}")
        check_relations(self.spec, self._shapes, self._offsets)
        self.group.attrs.update(_jsonable({**dict(sorted(self._attrs.items())), PROVENANCE_KEY: dict(provenance)}))


class RowAppender:
    """Rows of one array appended in order (see ArtifactWriter.appender); `close` completes the array.

    Writes only ever start on an inner-chunk boundary and come from this one process, so each chunk is encoded
    once with its final content: a shard written in several pieces ends byte-identical to one written at once.
    """

    def __init__(self, writer: ArtifactWriter, name: str, rows: int | None) -> None:
        self.writer, self.name, self.rows = writer, name, rows
        self.spec = writer._spec(name)
        self.where = f"{writer.spec.name}.{name}"
        self.dtype = np.dtype(self.spec.dtype)
        self.tail: tuple[int, ...] | None = None
        self.count = 0  # rows received
        self._pending: list[np.ndarray] = []
        self._pending_rows = 0
        self._written = 0  # rows in the zarr array
        self._arr: zarr.Array | None = None
        self._chunk = 0
        self._spool: Path | None = None
        self._offsets: list[np.ndarray] | None = [] if any(r.offsets == name for r in writer.spec.ragged) else None
        self.closed = False

    def append(self, values: np.ndarray) -> None:
        if self.closed:
            raise SchemaError(f"{self.where}: appended after close")
        values = np.asarray(values)
        if values.ndim != len(self.spec.dims):
            raise SchemaError(f"{self.where}: expected {len(self.spec.dims)} dims {self.spec.dims}, "
                              f"found {_describe(values.shape, values.dtype)}")
        tail = tuple(int(s) for s in values.shape[1:])
        if self.tail is None:
            self.tail = tail
        elif tail != self.tail:
            raise SchemaError(f"{self.where}: appended rows of shape {tail}, earlier rows had {self.tail}")
        values = np.ascontiguousarray(_checked(values, self.where, self.spec))
        if self.rows is not None and self.count + len(values) > self.rows:
            raise SchemaError(f"{self.where}: expected {self.rows} rows, found more ({self.count + len(values)})")
        self.count += len(values)
        if self._offsets is not None:
            self._offsets.append(values.astype(np.int64))
        if not len(values):
            return
        if self.rows is None:
            self._spool_write(values)
        else:
            self._push(values)

    # ---- direct path: the final length is known, the layout fixed from the start
    def _open(self, rows: int) -> None:
        tail = self.tail if self.tail is not None else tuple(self.writer.spec.sizes.get(d, 0) for d in self.spec.dims[1:])
        self.tail = tail
        self._arr, _ = self.writer._create(self.name, (rows, *tail))
        self._chunk = int(self._arr.chunks[0])

    def _push(self, values: np.ndarray) -> None:
        if self._arr is None:
            self._open(int(self.rows))  # type: ignore[arg-type]
        self._pending.append(values)
        self._pending_rows += len(values)
        if self._pending_rows >= self._chunk:
            self._flush(final=False)

    def _flush(self, final: bool) -> None:
        if not self._pending_rows:
            return
        block = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
        n = len(block) if final else (len(block) // self._chunk) * self._chunk  # whole chunks until the end
        if n:
            self._arr[self._written : self._written + n] = block[:n]  # type: ignore[index]
            self._written += n
        rest = block[n:]
        self._pending = [rest] if len(rest) else []
        self._pending_rows = len(rest)

    # ---- spooled path: raw rows in a file beside the artifact, copied in once the length is known
    def _spool_write(self, values: np.ndarray) -> None:
        if self._spool is None:
            self._spool = Path(tempfile.mkdtemp(prefix=f".{self.writer.path.name}.spool-", dir=self.writer.path.parent))
        with open(self._spool / "rows.bin", "ab") as fh:
            values.tofile(fh)

    def close(self) -> None:
        if self.closed:
            return
        if self.rows is not None and self.count != self.rows:
            raise SchemaError(f"{self.where}: expected {self.rows} rows, found {self.count}")
        if self.rows is None:
            self.rows = self.count
            spool = self._spool
            self._open(self.count)
            if spool is not None:
                row_bytes = self.dtype.itemsize * math.prod(self.tail or ())
                with open(spool / "rows.bin", "rb") as fh:
                    for lo in range(0, self.count, self._chunk):  # one chunk in memory at a time
                        n = min(self._chunk, self.count - lo)
                        block = np.fromfile(fh, dtype=self.dtype, count=n * row_bytes // self.dtype.itemsize)
                        self._arr[lo : lo + n] = block.reshape((n, *(self.tail or ())))  # type: ignore[index]
                shutil.rmtree(spool, ignore_errors=True)
                self._spool = None
        elif self._arr is None:
            self._open(self.count)  # zero rows expected and given
        self._flush(final=True)
        self.closed = True
        w = self.writer
        w._shapes[self.name] = (self.count, *(self.tail or ()))
        if self._offsets is not None:
            w._offsets[self.name] = np.concatenate(self._offsets) if self._offsets else np.zeros(0, dtype=np.int64)
        w._appenders.pop(self.name, None)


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

    def reader(self, name: str) -> RowReader:
        """Row ranges of an array read in (roughly) increasing order, one decoded chunk span at a time."""
        return RowReader(self.array(name))

    def ragged(self, offsets: str, name: str, index: int) -> np.ndarray:
        off = self.numpy(offsets)
        return self.array(name)[int(off[index]) : int(off[index + 1])]

    def __contains__(self, name: str) -> bool:
        return name in self.group


class RowReader:
    """Serves rows [lo, hi) of a zarr array, decoding one inner chunk at a time.

    Per-episode slices read straight from zarr would decode a whole chunk (~4 MiB) for every ~120-frame
    episode; read through this in (roughly) increasing order, each chunk is decoded about once. Only the
    current chunk is held and every read is a copy, so memory stays at one chunk per array, whatever the
    array's length and however long the caller keeps the rows.
    """

    def __init__(self, array: zarr.Array) -> None:
        self.array = array
        self.n = int(array.shape[0])
        self.chunk = max(1, int(array.chunks[0]))
        self._index = -1
        self._data: np.ndarray | None = None

    def _chunk(self, i: int) -> np.ndarray:
        if i != self._index:
            self._data, self._index = None, -1  # drop the old chunk before decoding the next
            self._data, self._index = self.array[i * self.chunk : min(self.n, (i + 1) * self.chunk)], i
        return self._data  # type: ignore[return-value]

    def read(self, lo: int, hi: int) -> np.ndarray:
        lo, hi = int(lo), min(int(hi), self.n)
        if hi <= lo:
            return np.asarray(self.array[lo:lo])
        first, last = lo // self.chunk, (hi - 1) // self.chunk
        parts = [self._chunk(i)[max(lo, i * self.chunk) - i * self.chunk : min(hi, (i + 1) * self.chunk) - i * self.chunk].copy()
                 for i in range(first, last + 1)]
        return parts[0] if len(parts) == 1 else np.concatenate(parts)


def _brief(exc: BaseException) -> str:
    """An exception from zarr or a codec on one line, bounded (a forged file may carry megabytes of text)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:200]}{'...' if len(text) > 200 else ''}"


#: the most an artifact may declare, uncompressed, before anything is allocated (a 1 KB zarr.json can
#: declare 10^12 frames); the paper-scale recording is ~0.6 GB
MAX_DECLARED_BYTES = 64 * 2**30
#: arrays above this declared size must have stored bytes within MAX_EXPANSION of it: zstd on real
#: sensor data gains 1-3x, and only a forged or truncated array declares gigabytes over nothing
EXPANSION_FLOOR = 256 * 2**20
MAX_EXPANSION = 1000


def _stored_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file() and p.name != "zarr.json") if path.is_dir() else 0


def check_declared_sizes(art: Artifact) -> None:
    """Refuse declared shapes too large to hold or far beyond the bytes stored, before reading any chunk."""
    total = 0
    for name in sorted(art.spec.arrays):
        if name not in art:
            continue
        arr = art.array(name)
        declared = math.prod(int(s) for s in arr.shape) * np.dtype(arr.dtype).itemsize
        total += declared
        where = f"{art.path}: {art.spec.name}.{name}"
        if declared > MAX_DECLARED_BYTES:
            raise SchemaError(f"{where}: expected at most {MAX_DECLARED_BYTES / 2**30:.0f} GiB declared, found shape "
                              f"{tuple(arr.shape)} = {declared / 2**30:.3g} GiB")
        stored = _stored_bytes(art.path / name)
        if declared > EXPANSION_FLOOR and declared > MAX_EXPANSION * stored:
            raise SchemaError(f"{where}: shape {tuple(arr.shape)} declares {declared / 2**20:.0f} MiB but only {stored} bytes "
                              f"are stored (more than {MAX_EXPANSION}x expansion: a truncated or forged array)")
    if total > MAX_DECLARED_BYTES:
        raise SchemaError(f"{art.path}: expected at most {MAX_DECLARED_BYTES / 2**30:.0f} GiB declared in all, "
                          f"found {total / 2**30:.3g} GiB")


def open_artifact(path: Path | str, spec: ArtifactSpec, require_dims: bool = True) -> Artifact:
    """Open and validate an artifact against its schema (dims, dtypes, sizes, offsets).

    Unreadable metadata (invalid zarr.json, an unknown codec, a forged array) is a SchemaError naming the
    artifact and the array, never a traceback from zarr.
    """
    path = Path(path)
    if not (path / "zarr.json").is_file():
        raise SchemaError(f"{path}: not a zarr v3 group (missing zarr.json); has its stage run?")
    try:
        group = zarr.open_group(store=str(path), mode="r", zarr_format=3)
        attrs = dict(group.attrs)
    except Exception as exc:  # noqa: BLE001 - zarr raises many types for a bad zarr.json
        raise SchemaError(f"{path}/zarr.json: expected zarr v3 group metadata, found unreadable ({_brief(exc)})") from None
    prov = attrs.get(PROVENANCE_KEY, {})
    meta = prov.get("schema", {}) if isinstance(prov, dict) else {}
    meta = meta if isinstance(meta, dict) else {}
    if meta and (meta.get("name"), meta.get("version")) != (spec.name, spec.version):
        raise SchemaError(f"{path}: expected schema {spec.name} v{spec.version}, found {meta.get('name')} v{meta.get('version')}")
    shapes: dict[str, tuple[int, ...]] = {}
    offsets: dict[str, np.ndarray] = {}
    ragged_offsets = {r.offsets for r in spec.ragged}
    for name, aspec in spec.arrays.items():
        where = f"{path}: {spec.name}.{name}"
        try:
            present = name in group
            arr = group[name] if present else None
        except Exception as exc:  # noqa: BLE001 - unknown codec, bad array metadata
            raise SchemaError(f"{where}: expected readable zarr v3 array metadata, found {_brief(exc)}") from None
        if arr is None:
            if name in spec.optional:
                continue
            raise SchemaError(f"{path}: array {name!r} missing (schema {spec.name} v{spec.version})")
        if not isinstance(arr, zarr.Array):
            raise SchemaError(f"{where}: expected an array, found a group")
        _check_array(where, aspec, tuple(arr.shape), arr.dtype, arr.metadata.dimension_names, require_dims)
        shapes[name] = tuple(arr.shape)
        if name in ragged_offsets:
            if math.prod(arr.shape) * 8 > EXPANSION_FLOOR:
                raise SchemaError(f"{where}: expected an offsets array below {EXPANSION_FLOOR // 2**20} MiB, found shape {tuple(arr.shape)}")
            try:
                offsets[name] = arr[...]
            except Exception as exc:  # noqa: BLE001 - truncated or corrupt chunk, codec failure
                raise SchemaError(f"{where}: expected readable chunks, found {_brief(exc)}") from None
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
        # A running stage that reads a target holds its lock shared: the swap waits for it, so no run ever
        # reads two versions of one input (deferred, not refused: the new outputs are complete and valid).
        locks = [artifact_lock(self.root, t) for t in sorted(set(self.targets.values()))]
        try:
            for lock in locks:
                if not lock.acquire(exclusive=True, blocking=False):
                    import sys

                    print(f"waiting: a running stage reads {lock.path.name[len('artifact-'):-len('.lock')].replace('%', '/')}; "
                          "committing when it finishes", file=sys.stderr, flush=True)
                    lock.acquire(exclusive=True, blocking=True)
            for key, target in self.targets.items():
                if target.exists() or target.is_symlink():
                    os.replace(target, old / key)
            for key, target in self.targets.items():
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(self.dir / "new" / key, target)
            _write_atomic(self.dir / "done", "")
        finally:
            for lock in locks:
                lock.release()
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


# ---------------------------------------------------------------------------------------- locks
LOCK_DIR = ".locks"  # under artifacts/: lock files, never artifacts (kept, so no unlink race on their inodes)


def _lock_path(root: Path, name: str) -> Path:
    d = Path(root) / LOCK_DIR
    d.mkdir(parents=True, exist_ok=True)
    return d / f"{name.replace('/', '%').replace('@', '-')}.lock"


class FileLock:
    """An flock(2) on a lock file under artifacts/.locks: released when closed or when the process dies
    (SIGKILL included), so a dead run never leaves a stale lock behind."""

    def __init__(self, root: Path, name: str) -> None:
        self.path = _lock_path(root, name)
        self._fd: int | None = None

    def acquire(self, exclusive: bool, blocking: bool) -> bool:
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        flags = (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | (0 if blocking else fcntl.LOCK_NB)
        try:
            fcntl.flock(fd, flags)
        except BlockingIOError:
            os.close(fd)
            return False
        self._fd = fd
        return True

    def holder(self) -> str:
        """What the holder wrote into the file (its pid and stage), for the message of a refused run."""
        try:
            return self.path.read_text()[:200].strip() or "unknown"
        except OSError:
            return "unknown"

    def write_holder(self, text: str) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, text.encode(), 0)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None


def artifact_lock(artifacts_root: Path, target: Path) -> FileLock:
    """The lock of one artifact path: readers hold it shared for a whole run, a commit takes it exclusive."""
    try:
        rel = Path(target).resolve().relative_to(Path(artifacts_root).resolve())
    except ValueError:
        rel = Path(Path(target).name)
    return FileLock(artifacts_root, f"artifact-{rel.as_posix()}")


def iter_arrays(group: zarr.Group) -> Iterator[tuple[str, zarr.Array]]:
    for name in sorted(group.array_keys()):
        yield name, group[name]  # type: ignore[misc]
