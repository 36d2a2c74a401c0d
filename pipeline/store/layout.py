"""The layout of every artifact: chunks of ~4 MiB and shards of ~128 MiB along the leading axis, the
provenance key, and the dask block alignment a shard needs (several tasks writing one shard lose data)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pipeline.errors import AlignmentError

CHUNK_BYTES = 4 * 2**20  # inner chunks of ~4 MiB
SHARD_BYTES = 128 * 2**20  # shards of ~128 MiB
PROVENANCE_KEY = "scf"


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
