"""Reading an artifact: opened and validated against its schema, arrays served whole, as dask, or as
forward row ranges (`RowReader`) that decode each chunk about once."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import zarr

from pipeline.errors import SchemaError
from pipeline.store.layout import PROVENANCE_KEY
from pipeline.store.validation import _check_array, check_relations
from schemas.artifacts import ArtifactSpec

if TYPE_CHECKING:  # dask.array costs 0.5 s to import; most stages never ask for it
    import dask.array as da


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
        return self.group[name]

    def numpy(self, name: str) -> np.ndarray:
        if name not in self._cache:
            self._cache[name] = self.array(name)[...]
        return self._cache[name]

    def dask(self, name: str) -> da.Array:
        import dask.array as da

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
        return self._data

    def read(self, lo: int, hi: int) -> np.ndarray:
        lo, hi = int(lo), min(int(hi), self.n)
        if hi <= lo:
            return np.asarray(self.array[lo:lo])
        first, last = lo // self.chunk, (hi - 1) // self.chunk
        parts = [
            self._chunk(i)[
                max(lo, i * self.chunk) - i * self.chunk : min(hi, (i + 1) * self.chunk) - i * self.chunk
            ].copy()
            for i in range(first, last + 1)
        ]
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
    return (
        sum(p.stat().st_size for p in path.rglob("*") if p.is_file() and p.name != "zarr.json") if path.is_dir() else 0
    )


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
            raise SchemaError(
                f"{where}: expected at most {MAX_DECLARED_BYTES / 2**30:.0f} GiB declared, found shape "
                f"{tuple(arr.shape)} = {declared / 2**30:.3g} GiB"
            )
        stored = _stored_bytes(art.path / name)
        if declared > EXPANSION_FLOOR and declared > MAX_EXPANSION * stored:
            raise SchemaError(
                f"{where}: shape {tuple(arr.shape)} declares {declared / 2**20:.0f} MiB but only {stored} bytes "
                f"are stored (more than {MAX_EXPANSION}x expansion: a truncated or forged array)"
            )
    if total > MAX_DECLARED_BYTES:
        raise SchemaError(
            f"{art.path}: expected at most {MAX_DECLARED_BYTES / 2**30:.0f} GiB declared in all, "
            f"found {total / 2**30:.3g} GiB"
        )


def check_chunks_present(art: Artifact) -> None:
    """Refuse an array whose storage lacks a chunk (a shard, where sharded) of its declared shape.

    zarr reads an absent chunk as the fill value, so a deleted file would import as zeros; only an artifact
    written with every chunk (`ArtifactWriter(every_chunk=True)`, as `scf world export` writes recordings) can
    be held to this. The keys come from the array's own metadata (its chunk grid and key encoding).
    """
    for name in sorted(art.spec.arrays):
        if name not in art:
            continue
        arr = art.array(name)
        grid = [math.ceil(s / c) for s, c in zip(arr.shape, arr.shards or arr.chunks, strict=True)]
        keys = [arr.metadata.encode_chunk_key(c) for c in itertools.product(*(range(n) for n in grid))]
        missing = [k for k in keys if not (art.path / name / k).is_file()]
        if missing:
            raise SchemaError(
                f"{art.path}: {art.spec.name}.{name}: expected all {len(keys)} chunk files of shape "
                f"{tuple(arr.shape)}, found {len(missing)} missing ({name}/{missing[0]} first; zarr "
                "would read it as zeros: deleted, or left out by an exporter writing without zarr's "
                "config write_empty_chunks=True)"
            )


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
        raise SchemaError(
            f"{path}/zarr.json: expected zarr v3 group metadata, found unreadable ({_brief(exc)})"
        ) from None
    prov = attrs.get(PROVENANCE_KEY, {})
    meta = prov.get("schema", {}) if isinstance(prov, dict) else {}
    meta = meta if isinstance(meta, dict) else {}
    if meta and (meta.get("name"), meta.get("version")) != (spec.name, spec.version):
        raise SchemaError(
            f"{path}: expected schema {spec.name} v{spec.version}, found {meta.get('name')} v{meta.get('version')}"
        )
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
                raise SchemaError(
                    f"{where}: expected an offsets array below {EXPANSION_FLOOR // 2**20} MiB, "
                    f"found shape {tuple(arr.shape)}"
                )
            try:
                offsets[name] = arr[...]
            except Exception as exc:  # noqa: BLE001 - truncated or corrupt chunk, codec failure
                raise SchemaError(f"{where}: expected readable chunks, found {_brief(exc)}") from None
    check_relations(spec, shapes, offsets)
    return Artifact(path=path, spec=spec, group=group)


def iter_arrays(group: zarr.Group) -> Iterator[tuple[str, zarr.Array]]:
    for name in sorted(group.array_keys()):
        yield name, group[name]
