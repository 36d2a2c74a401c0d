"""Writing an artifact: whole arrays (numpy or shard-aligned dask), ragged groups, and rows appended in
order (`ArtifactWriter.appender`), each chunk encoded once with its final content."""

from __future__ import annotations

import json
import math
import shutil
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import zarr

from pipeline.errors import SchemaError
from pipeline.store.layout import PROVENANCE_KEY, check_block_alignment, chunk_rows
from pipeline.store.validation import _check_array, _checked, _describe, check_relations
from schemas.artifacts import ArraySpec, ArtifactSpec

if TYPE_CHECKING:  # dask.array costs 0.5 s to import; most stages never write one
    import dask.array as da


class ArtifactWriter:
    """Writes one artifact's arrays into a fresh zarr v3 group, checking each against the schema."""

    def __init__(self, path: Path, spec: ArtifactSpec, every_chunk: bool = False) -> None:
        self.path = Path(path)
        self.spec = spec
        # zarr leaves out a chunk that holds only the fill value; a file meant to be checked for deleted
        # chunks (an exported recording, reading.check_chunks_present) writes every one
        self._config = {"write_empty_chunks": True} if every_chunk else None
        self.group = zarr.open_group(store=str(self.path), mode="w", zarr_format=3)
        self._shapes: dict[str, tuple[int, ...]] = {}
        self._offsets: dict[str, np.ndarray] = {}
        self._attrs: dict[str, Any] = {}
        self._appenders: dict[str, RowAppender] = {}

    def array_spec(self, name: str) -> ArraySpec:
        if name not in self.spec.arrays:
            raise SchemaError(
                f"{self.spec.name}: array {name!r} is not in the schema (known: {', '.join(self.spec.arrays)})"
            )
        return self.spec.arrays[name]

    def create_array(self, name: str, shape: tuple[int, ...]) -> tuple[zarr.Array, int]:
        """The array `name` with its final layout (and its shard's rows), its metadata from the schema."""
        spec = self.array_spec(name)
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
            config=self._config,
        )
        return arr, shard

    def write(self, name: str, values: np.ndarray | da.Array) -> None:
        """Write a whole array (numpy, or dask whose blocks along axis 0 align with shards)."""
        spec = self.array_spec(name)
        where = f"{self.spec.name}.{name}"
        if name in self._appenders:
            raise SchemaError(f"{where}: written twice (an appender is open for it)")
        _check_array(where, spec, tuple(values.shape), spec.dtype, None)
        shape = tuple(int(s) for s in values.shape)
        dask_array = sys.modules.get("dask.array")  # a dask array exists only where dask.array was imported
        if dask_array is not None and isinstance(values, dask_array.Array):
            values = values.rechunk({i: -1 for i in range(1, values.ndim)})
            check_block_alignment(name, values.chunks[0], chunk_rows(shape, np.dtype(spec.dtype).itemsize)[1])
            arr, _ = self.create_array(name, shape)
            dask_array.store(values.map_blocks(_checked, where=where, spec=spec, dtype=spec.dtype), arr, lock=False)
        else:
            values = _checked(np.asarray(values), where, spec)
            arr, _ = self.create_array(name, shape)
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
            spec = self.array_spec(name)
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

    def completed(self, name: str, shape: tuple[int, ...], offsets: np.ndarray | None = None) -> None:
        """An appender's array is whole: its shape (and offsets, for a ragged index) join the final checks."""
        self._shapes[name] = shape
        if offsets is not None:
            self._offsets[name] = offsets
        self._appenders.pop(name, None)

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
        self.spec = writer.array_spec(name)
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
            raise SchemaError(
                f"{self.where}: expected {len(self.spec.dims)} dims {self.spec.dims}, "
                f"found {_describe(values.shape, values.dtype)}"
            )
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
        tail = (
            self.tail if self.tail is not None else tuple(self.writer.spec.sizes.get(d, 0) for d in self.spec.dims[1:])
        )
        self.tail = tail
        self._arr, _ = self.writer.create_array(self.name, (rows, *tail))
        self._chunk = int(self._arr.chunks[0])

    def _push(self, values: np.ndarray) -> None:
        if self._arr is None:
            self._open(int(self.rows))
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
            self._arr[self._written : self._written + n] = block[:n]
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
                        self._arr[lo : lo + n] = block.reshape((n, *(self.tail or ())))
                shutil.rmtree(spool, ignore_errors=True)
                self._spool = None
        elif self._arr is None:
            self._open(self.count)  # zero rows expected and given
        self._flush(final=True)
        self.closed = True
        offsets = None
        if self._offsets is not None:
            offsets = np.concatenate(self._offsets) if self._offsets else np.zeros(0, dtype=np.int64)
        self.writer.completed(self.name, (self.count, *(self.tail or ())), offsets)


def _jsonable(obj: Any) -> Any:
    """Round-trip through JSON so tuples, numpy scalars and key order are stored canonically."""
    return json.loads(json.dumps(obj, sort_keys=True, default=lambda o: o.item() if hasattr(o, "item") else str(o)))
