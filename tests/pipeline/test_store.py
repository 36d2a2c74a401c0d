"""The artifact store: round trips, schema violations, shard alignment, atomic commit, recovery."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import dask.array as da
import numpy as np
import pytest
import xarray as xr
import zarr

from pipeline.errors import AlignmentError, SchemaError
from pipeline.store import (
    LOCK_DIR,
    ArtifactWriter,
    Staging,
    check_block_alignment,
    check_chunks_present,
    chunk_rows,
    content_hash,
    open_artifact,
    recover,
)
from schemas.artifacts import ArraySpec, ArtifactSpec, RaggedSpec, offsets_dim

SPEC = ArtifactSpec(
    name="demo",
    version=2,
    sizes={"xyz": 3},
    arrays={
        "pos": ArraySpec(dims=("frame", "xyz"), dtype="float32", units="m"),
        "prob": ArraySpec(dims=("frame",), dtype="float64", units="1", bounds=(0.0, 1.0)),
        "label": ArraySpec(dims=("frame",), dtype="int8", units="index"),
        "item": ArraySpec(dims=("contact", "xyz"), dtype="float64", units="N"),
        "item_offsets": ArraySpec(dims=(offsets_dim("frame"),), dtype="int64", units="index"),
    },
    ragged=(RaggedSpec(offsets="item_offsets", over="frame", data=("item",)),),
    attrs=("note",),
)


def _write(path: Path, n: int = 5, **overrides) -> None:
    rng = np.random.default_rng(0)
    w = ArtifactWriter(path, SPEC)
    w.write("pos", overrides.get("pos", rng.normal(size=(n, 3))))
    w.write("prob", overrides.get("prob", rng.uniform(size=n)))
    w.write("label", overrides.get("label", np.arange(n)))
    w.write_ragged("item_offsets", {"item": overrides.get("items", [rng.normal(size=(i % 3, 3)) for i in range(n)])})
    w.set_attrs(note="hello")
    w.finalize({"stage": "test"})


def test_round_trip_values_dims_units_and_provenance(tmp_path: Path) -> None:
    items = [np.full((k, 3), float(k)) for k in (0, 2, 1, 0, 3)]
    pos = np.arange(15.0).reshape(5, 3)
    _write(tmp_path / "a.zarr", pos=pos, items=items)
    art = open_artifact(tmp_path / "a.zarr", SPEC)
    np.testing.assert_array_equal(art.numpy("pos"), pos.astype(np.float32))
    assert art.array("pos").metadata.dimension_names == ("frame", "xyz")
    assert art.array("item").attrs["units"] == "N"
    np.testing.assert_array_equal(art.numpy("item_offsets"), [0, 0, 2, 3, 3, 6])
    for i, expected in enumerate(items):
        np.testing.assert_array_equal(art.ragged("item_offsets", "item", i), expected)
    assert art.attrs["note"] == "hello" and art.provenance == {"stage": "test"}
    ds = xr.open_zarr(tmp_path / "a.zarr", consolidated=False)
    assert ds["pos"].dims == ("frame", "xyz") and ds.sizes["contact"] == 6
    np.testing.assert_array_equal(da.from_zarr(art.array("pos")).compute(), art.numpy("pos"))


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"pos": np.zeros((5, 4))}, r"demo\.pos: dim 'xyz' expected size 3"),
        ({"pos": np.zeros(5)}, r"demo\.pos: expected 2 dims"),
        ({"prob": np.full(5, 1.5)}, r"demo\.prob: expected values within \[0.0, 1.0\]"),
        ({"prob": np.zeros(4)}, r"dim 'frame' expected size"),
        ({"label": np.array([0, 1, 2, 3, 300])}, r"demo\.label: values do not fit dtype int8"),
        ({"label": np.zeros(5, dtype=np.float64)}, r"demo\.label: expected dtype int8, found float64"),
        ({"items": [np.zeros((1, 3))] * 4}, r"item_offsets: expected length frame\+1 = 6, found 5"),
    ],
)
def test_schema_violations_are_refused_with_the_array_named(tmp_path: Path, overrides: dict, match: str) -> None:
    with pytest.raises(SchemaError, match=match):
        _write(tmp_path / "bad.zarr", **overrides)


def test_missing_array_and_attrs_and_unknown_array(tmp_path: Path) -> None:
    w = ArtifactWriter(tmp_path / "m.zarr", SPEC)
    with pytest.raises(SchemaError, match="array 'nope' is not in the schema"):
        w.write("nope", np.zeros(3))
    w.write("pos", np.zeros((2, 3)))
    with pytest.raises(SchemaError, match="arrays missing from the output: prob, label, item, item_offsets"):
        w.finalize({})


def test_read_validation_catches_a_tampered_artifact(tmp_path: Path) -> None:
    _write(tmp_path / "a.zarr")
    g = zarr.open_group(str(tmp_path / "a.zarr"), mode="a")
    del g["label"]
    g.create_array("label", shape=(5,), dtype="float32", dimension_names=("frame",))
    with pytest.raises(SchemaError, match=r"label: expected dtype int8, found float32"):
        open_artifact(tmp_path / "a.zarr", SPEC)
    other = SPEC.model_copy(update={"version": 3})
    with pytest.raises(SchemaError, match="not a zarr v3 group"):
        open_artifact(tmp_path / "missing.zarr", other)


def test_every_chunk_is_written_and_a_deleted_one_is_refused_not_read_as_zeros(tmp_path: Path) -> None:
    def written(path: Path, every_chunk: bool) -> Path:
        w = ArtifactWriter(path, SPEC, every_chunk=every_chunk)
        w.write("pos", np.zeros((5, 3)))  # all fill value: zarr leaves such a chunk out unless asked
        w.write("prob", np.full(5, 0.5))
        w.write("label", np.arange(5))
        w.write_ragged("item_offsets", {"item": [np.ones((1, 3))] * 5})
        w.set_attrs(note="x")
        w.finalize({})
        return path

    sparse = open_artifact(written(tmp_path / "sparse.zarr", every_chunk=False), SPEC)
    with pytest.raises(SchemaError, match=r"demo\.pos: expected all 1 chunk files of shape \(5, 3\), found 1 missing"):
        check_chunks_present(sparse)
    full = open_artifact(written(tmp_path / "full.zarr", every_chunk=True), SPEC)
    check_chunks_present(full)
    np.testing.assert_array_equal(full.numpy("pos"), np.zeros((5, 3), np.float32))
    next((tmp_path / "full.zarr" / "prob" / "c").iterdir()).unlink()
    with pytest.raises(SchemaError, match=r"demo\.prob: expected all 1 chunk files .* \(prob/c/0 first"):
        check_chunks_present(open_artifact(tmp_path / "full.zarr", SPEC))


def test_chunks_and_shards_along_the_leading_axis() -> None:
    chunk, shard = chunk_rows((10_000_000, 126, 3), 4)
    assert chunk * 126 * 3 * 4 <= 4 * 2**20 and shard % chunk == 0
    assert shard * 126 * 3 * 4 <= 128 * 2**20
    assert chunk_rows((0, 3), 8) == (1, 1)
    assert chunk_rows((10, 3), 8) == (10, 10)


def test_dask_blocks_must_align_with_shards(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from pipeline.store import layout as store

    monkeypatch.setattr(store, "CHUNK_BYTES", 12 * 4)  # 4 rows of 3 float32 per chunk
    monkeypatch.setattr(store, "SHARD_BYTES", 12 * 8)  # 8 rows per shard
    w = ArtifactWriter(tmp_path / "d.zarr", SPEC)
    data = np.arange(60, dtype=np.float32).reshape(20, 3)
    with pytest.raises(AlignmentError, match=r"not multiples of the shard size 8"):
        w.write("pos", da.from_array(data, chunks=(5, 3)))
    w.write("pos", da.from_array(data, chunks=(8, 3)))
    np.testing.assert_array_equal(zarr.open_array(str(tmp_path / "d.zarr" / "pos"))[...], data)
    check_block_alignment("x", (8, 8, 3), 8)  # a short last block is fine
    with pytest.raises(AlignmentError):
        check_block_alignment("x", (8, 4, 8), 8)


def test_same_content_same_hash(tmp_path: Path) -> None:
    _write(tmp_path / "a.zarr")
    _write(tmp_path / "b.zarr")
    assert content_hash(tmp_path / "a.zarr") == content_hash(tmp_path / "b.zarr")
    _write(tmp_path / "c.zarr", label=np.array([0, 1, 2, 3, 5]))
    assert content_hash(tmp_path / "c.zarr") != content_hash(tmp_path / "a.zarr")


def test_commit_replaces_and_discard_keeps_the_previous(tmp_path: Path) -> None:
    root = tmp_path / "artifacts"
    root.mkdir()
    target = root / "x.zarr"
    s = Staging(root, "x")
    _write(s.path_for(target), label=np.array([1, 1, 1, 1, 1]))
    s.commit()
    first = content_hash(target)
    s2 = Staging(root, "x")
    _write(s2.path_for(target), label=np.array([2, 2, 2, 2, 2]))
    s2.discard()  # a failed run
    assert content_hash(target) == first
    s3 = Staging(root, "x")
    _write(s3.path_for(target), label=np.array([3, 3, 3, 3, 3]))
    s3.commit()
    assert open_artifact(target, SPEC).numpy("label").tolist() == [3] * 5
    assert [p.name for p in root.iterdir() if p.name != LOCK_DIR] == ["x.zarr"]


def test_recover_restores_an_artifact_cut_between_the_two_renames(tmp_path: Path) -> None:
    root = tmp_path / "artifacts"
    root.mkdir()
    target = root / "x.zarr"
    s = Staging(root, "x")
    _write(s.path_for(target))
    s.commit()
    before = content_hash(target)
    # simulate a run killed after moving the old artifact aside, before moving the new one in
    dead = Staging(root, "x")
    built = dead.path_for(target)
    _write(built)
    (dead.dir / "old").mkdir()
    os.replace(target, dead.dir / "old" / built.name)
    dead_name = dead.dir.with_name(dead.dir.name.replace(f"-{os.getpid()}-", "-999999999-"))
    os.replace(dead.dir, dead_name)
    recover(root)
    assert content_hash(target) == before
    assert [p.name for p in root.iterdir() if p.name != LOCK_DIR] == ["x.zarr"]


def test_a_commit_cut_short_rolls_back_every_output(tmp_path: Path) -> None:
    root = tmp_path / "artifacts"
    root.mkdir()
    a, b = root / "a.zarr", root / "b.zarr"
    s = Staging(root, "x")
    _write(s.path_for(a), label=np.array([1] * 5))
    _write(s.path_for(b), label=np.array([1] * 5))
    s.commit()
    before = content_hash(a), content_hash(b)
    # a second run killed after both old outputs moved aside and the first new one moved in
    dead = Staging(root, "x")
    ka, kb = dead.path_for(a), dead.path_for(b)
    _write(ka, label=np.array([2] * 5))
    _write(kb, label=np.array([2] * 5))
    (dead.dir / "old").mkdir()
    os.replace(a, dead.dir / "old" / ka.name)
    os.replace(b, dead.dir / "old" / kb.name)
    os.replace(ka, a)
    os.replace(dead.dir, dead.dir.with_name(dead.dir.name.replace(f"-{os.getpid()}-", "-999999999-")))
    recover(root)
    assert (content_hash(a), content_hash(b)) == before
    assert sorted(p.name for p in root.iterdir() if p.name != LOCK_DIR) == ["a.zarr", "b.zarr"]


# ---------------------------------------------------------------------------------------- streaming writes
def _appended(path: Path, pos: np.ndarray, items: list[np.ndarray], pieces: list[int], *, known: bool) -> None:
    """The artifact of _write, written with appenders in ragged pieces (rows known up front, or spooled)."""
    rng = np.random.default_rng(0)
    n = len(pos)
    rng.normal(size=(n, 3))  # the draws _write makes (its defaults are evaluated even when overridden)
    prob, label = rng.uniform(size=n), np.arange(n)
    w = ArtifactWriter(path, SPEC)
    apps = {k: w.appender(k, n if known else None) for k in ("pos", "prob", "label")}
    item_off, item = w.appender("item_offsets", n + 1 if known else None), w.appender("item")
    item_off.append(np.zeros(1, dtype=np.int64))
    bounds = np.concatenate([[0], np.cumsum(pieces)])
    base = 0
    for lo, hi in itertools.pairwise(bounds):
        for k, v in (("pos", pos), ("prob", prob), ("label", label)):
            apps[k].append(v[lo:hi])
        lengths = np.array([len(a) for a in items[lo:hi]], dtype=np.int64)
        item_off.append(base + np.cumsum(lengths))
        base += int(lengths.sum())
        item.append(np.concatenate(items[lo:hi]) if hi > lo else np.zeros((0, 3)))
    w.set_attrs(note="hello")
    w.finalize({"stage": "test"})  # closes the appenders: the tail, and the spooled copy


@pytest.mark.parametrize("known", [True, False])
def test_appended_in_pieces_is_byte_identical_to_one_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, known: bool
) -> None:
    from pipeline.store import layout as store

    monkeypatch.setattr(store, "CHUNK_BYTES", 48)  # 4 rows of pos per chunk, 16 per shard: many of both
    monkeypatch.setattr(store, "SHARD_BYTES", 192)
    n = 37
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(n, 3))
    pos[8:16] = 0.0  # whole chunks of fill value: left out of the shard in both writes
    items = [rng.normal(size=(i % 3, 3)) for i in range(n)]
    _write(tmp_path / "one.zarr", n=n, pos=pos, items=items)
    _appended(tmp_path / "app.zarr", pos, items, [1, 5, 0, 11, 3, 17], known=known)
    assert content_hash(tmp_path / "app.zarr") == content_hash(tmp_path / "one.zarr")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["app.zarr", "one.zarr"]  # no spool left behind
    art = open_artifact(tmp_path / "app.zarr", SPEC)
    assert art.array("pos").chunks[0] < art.array("pos").shards[0] < n


def test_appender_refuses_wrong_counts_shapes_and_values(tmp_path: Path) -> None:
    w = ArtifactWriter(tmp_path / "a.zarr", SPEC)
    pos = w.appender("pos", 4)
    pos.append(np.zeros((3, 3)))
    with pytest.raises(SchemaError, match="expected 4 rows, found more"):
        pos.append(np.zeros((2, 3)))
    with pytest.raises(SchemaError, match="expected 4 rows, found 3"):
        pos.close()
    with pytest.raises(SchemaError, match=r"demo\.prob: expected values within \[0.0, 1.0\]"):
        w.appender("prob").append(np.array([0.5, 2.0]))
    label = w.appender("label")
    label.append(np.zeros(2, dtype=np.int64))
    with pytest.raises(SchemaError, match="expected 1 dims"):
        label.append(np.zeros((2, 1), dtype=np.int64))
    with pytest.raises(SchemaError, match="expected dtype int8, found float64"):
        label.append(np.zeros(2))
    with pytest.raises(SchemaError, match="written twice"):
        w.appender("label")


def test_a_run_that_dies_mid_stream_leaves_the_previous_artifact(tmp_path: Path) -> None:
    """Appended blocks land in staging like any write: nothing reaches the target before commit."""
    root = tmp_path / "artifacts"
    root.mkdir()
    _write(root / "a.zarr")
    before = content_hash(root / "a.zarr")
    staging = Staging(root, "stage")
    w = ArtifactWriter(staging.path_for(root / "a.zarr"), SPEC)
    w.appender("pos", 10).append(np.ones((9, 3)))
    w.appender("item").append(np.ones((4, 3)))  # spooled beside the staged artifact
    staging.discard()  # what run_stage does when run(ctx) raises
    assert content_hash(root / "a.zarr") == before
    assert sorted(p.name for p in root.iterdir() if p.name != LOCK_DIR) == ["a.zarr"]


def test_row_reader_serves_forward_reads_from_decoded_chunks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from pipeline.store import layout as store

    monkeypatch.setattr(store, "CHUNK_BYTES", 48)
    pos = np.arange(37 * 3, dtype=np.float32).reshape(37, 3)
    _write(tmp_path / "a.zarr", n=37, pos=pos)
    reader = open_artifact(tmp_path / "a.zarr", SPEC).reader("pos")
    for lo, hi in ((0, 3), (3, 3), (2, 11), (11, 37), (5, 6), (36, 37)):  # forward, overlapping, then back
        np.testing.assert_array_equal(reader.read(lo, hi), pos[lo:hi])
