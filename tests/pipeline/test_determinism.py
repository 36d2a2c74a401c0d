"""Same params and seed → the same bytes, whatever the scheduler."""

from __future__ import annotations

import shutil
from pathlib import Path

import dask.array as da
import pytest
import xarray as xr
import zarr

from pipeline.context import run_stage
from pipeline.store import content_hash
from tests.conftest import write_params


def test_two_runs_and_two_schedulers_give_identical_bytes(workdir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run_stage("tools")
    first = content_hash(workdir / "artifacts/tools.zarr")
    shutil.rmtree(workdir / "artifacts")
    monkeypatch.setenv("SCF_DASK_ADDRESS", "")  # local process pool
    run_stage("tools")
    assert content_hash(workdir / "artifacts/tools.zarr") == first
    write_params(workdir / "params.yaml", {"seed": 8})
    run_stage("tools")
    assert content_hash(workdir / "artifacts/tools.zarr") != first


def test_every_array_opens_with_dask_and_xarray(tiny_tools: Path) -> None:
    group = zarr.open_group(str(tiny_tools), mode="r")
    names = sorted(group.array_keys())
    assert names
    for name in names:
        assert da.from_zarr(group[name]).compute().shape == group[name].shape
    ds = xr.open_zarr(tiny_tools, consolidated=False)
    assert sorted(ds.data_vars) == names
    assert ds["points"].dims == ("tool", "point", "xyz")
    assert ds.attrs["scf"]["stage"] == "tools"
