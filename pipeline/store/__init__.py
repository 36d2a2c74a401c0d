"""The artifact store: zarr v3 groups validated against their schema, written atomically.

Layout rules (`layout`): arrays chunked and sharded along their leading axis, `dimension_names` and `units`
on every array, one namespaced provenance key `scf` in the group attributes (no timestamps), ragged data
flat with offsets. `validation` checks arrays against their ArtifactSpec on write and on read; `writing`
and `reading` are the two sides of an artifact; `staging` builds a stage's outputs under
`artifacts/.tmp-<stage>-<pid>-<rand>/` and `commit` moves them into place, so a crash leaves the previous
artifact (or none), never a partial one; `locks` keeps runs and readers apart; `hashing` names contents.
This module is the public API: import from `pipeline.store` (the sizes CHUNK_BYTES and SHARD_BYTES are
read from `pipeline.store.layout`, where a test patches them).
"""

from __future__ import annotations

from pipeline.store.hashing import content_hash
from pipeline.store.layout import PROVENANCE_KEY, check_block_alignment, chunk_rows
from pipeline.store.locks import LOCK_DIR, FileLock, artifact_lock
from pipeline.store.reading import (
    Artifact,
    RowReader,
    check_chunks_present,
    check_declared_sizes,
    iter_arrays,
    open_artifact,
)
from pipeline.store.staging import TMP_PREFIX, Staging, recover
from pipeline.store.validation import check_relations, check_values
from pipeline.store.writing import ArtifactWriter, RowAppender

__all__ = [
    "LOCK_DIR",
    "PROVENANCE_KEY",
    "TMP_PREFIX",
    "Artifact",
    "ArtifactWriter",
    "FileLock",
    "RowAppender",
    "RowReader",
    "Staging",
    "artifact_lock",
    "check_block_alignment",
    "check_chunks_present",
    "check_declared_sizes",
    "check_relations",
    "check_values",
    "chunk_rows",
    "content_hash",
    "iter_arrays",
    "open_artifact",
    "recover",
]
