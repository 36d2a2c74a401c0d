"""The scheduler is a runtime setting: sync and a two-worker LocalCluster write byte-identical artifacts, and the
streaming writes give the same data whatever the chunk layout they are cut into."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import zarr

from pipeline.context import run_stage
from pipeline.store import content_hash
from pipeline.store import layout as store

SIM_STAGES = ("tools", "simulate", "tactile", "label-prob", "label-force", "measure", "calibrate", "label-real")
OUTPUTS = (
    "tools.zarr",
    "sim/dynamics.zarr",
    "sim/tactile.zarr",
    "sim/label_prob.zarr",
    "sim/label_force.zarr",
    "real/measured.zarr",
    "real/calibration.zarr",
    "real/oracle.zarr",
    "real/calibration.json",
    "real/labels.zarr",
)


def _run_all(monkeypatch: pytest.MonkeyPatch, address: str) -> dict[str, str]:
    monkeypatch.setenv("SCF_DASK_ADDRESS", address)
    for stage in SIM_STAGES:
        run_stage(stage)
    return {o: content_hash(Path("artifacts") / o) for o in OUTPUTS}


def _contents(root: Path) -> dict[str, object]:
    """Every array's values and every attribute but the provenance (which holds the inputs' hashes)."""
    out: dict[str, object] = {}
    for o in OUTPUTS:
        if not o.endswith(".zarr"):
            continue
        g = zarr.open_group(str(root / "artifacts" / o), mode="r")
        out[o] = {k: v for k, v in g.attrs.items() if k != "scf"}
        out.update({f"{o}/{n}": a[...] for n, a in g.arrays()})
    return out


def test_sync_and_local_cluster_give_identical_bytes(workdir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from distributed import LocalCluster

    sync = _run_all(monkeypatch, "sync")
    contents = _contents(workdir)
    shutil.rmtree(workdir / "artifacts")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        distributed = _run_all(monkeypatch, cluster.scheduler_address)
        assert distributed == sync
        # a layout of many chunks and shards: episodes finish out of order on the cluster and are appended
        # across chunk and shard boundaries; the data must not change (the bytes do: the layout is in them)
        shutil.rmtree(workdir / "artifacts")
        monkeypatch.setattr(store, "CHUNK_BYTES", 32 * 2**10)
        monkeypatch.setattr(store, "SHARD_BYTES", 128 * 2**10)
        _run_all(monkeypatch, cluster.scheduler_address)
    small = _contents(workdir)
    force = zarr.open_group(str(workdir / "artifacts/sim/label_force.zarr"), mode="r")["force"]
    assert force.shards[0] < force.shape[0]  # the small layout did cut the run into several shards
    assert small.keys() == contents.keys()
    for key, value in contents.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(small[key], value, err_msg=key)
        else:
            assert small[key] == value, key


def _square(x: int) -> int:
    return x * x


def _negate(x: int) -> int:
    return -x


def test_consecutive_maps_on_a_cluster_never_see_each_others_results(monkeypatch: pytest.MonkeyPatch) -> None:
    """Regression: equal task keys across two calls made a cluster return the first call's items."""
    from distributed import LocalCluster

    from pipeline.runtime import map_items

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        monkeypatch.setenv("SCF_DASK_ADDRESS", cluster.scheduler_address)
        assert map_items(_square, [1, 2, 3], label="a") == [1, 4, 9]
        assert map_items(_negate, [1, 2, 3], label="b") == [-1, -2, -3]
