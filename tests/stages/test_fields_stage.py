"""Stage fields on the tiny pipeline: the export is `learning.predict`'s prediction bit for bit, its geometry and parts
are the sources', xarray opens it with named dims, the format doc's example runs, bad input exits 2."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from commands.cli import app
from learning.predict import MEASURED_KEYS, load_model, predict, recording_inputs
from physics.labels import place_points_per_frame
from pipeline.context import StageContext, run_stage
from pipeline.params import load_params
from pipeline.registry import get_stage
from pipeline.store import open_artifact
from schemas.fields import MEASURED_FIELDS, SIM_FIELDS
from schemas.semantic import PARTS
from stages.datasets import SIM_INPUTS, marker_calibration, sim_source, splits
from tests.conftest import REPO, write_params

runner = CliRunner()
# batch 2: chunks of 16 frames, so the tiny sources span several predict calls (the chunking keeps the bytes)
CHUNK_FRAMES = 16  # learning.fields.CHUNK_BATCHES * FAST's batch
FAST = {"semantic": {"steps": 3, "batch": 2}, "fields": {"batch": 2, "frame_stride": 2, "sim_episodes": 2}}


@pytest.fixture(scope="module")
def root(tiny_pipeline: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the tiny pipeline with aligned trained, the semantic field and the export run."""
    r = tmp_path_factory.mktemp("fields") / "root"
    shutil.copytree(tiny_pipeline, r, ignore=shutil.ignore_patterns(".locks"))
    write_params(r / "params.yaml", FAST)
    for stage in ("train@sim-only", "train@aligned", "semantic", "fields"):
        run_stage(stage, "params.yaml", root=r)
    return r


def _ctx(root: Path) -> StageContext:
    stage = get_stage("fields")
    return StageContext(
        stage=stage,
        params=load_params(root / "params.yaml"),
        params_path=Path("params.yaml"),
        root=root,
        staging=None,
        streams=stage.rng_streams(),
    )


def _open(root: Path, side: str) -> dict[str, np.ndarray]:
    art = open_artifact(root / f"artifacts/fields/{side}.zarr", SIM_FIELDS if side == "sim" else MEASURED_FIELDS)
    return {k: art.numpy(k) for k in SIM_FIELDS.arrays} | {"attrs": art.attrs}


def _assert_prediction(out: dict, pred: object, threshold: float) -> None:
    assert np.array_equal(out["contact_prob"], pred.prob.astype(np.float32))
    assert np.array_equal(out["force"], pred.force.astype(np.float32))
    assert np.array_equal(out["contact"], pred.decision)
    if threshold is not None:  # the calibrated decision is the probability at the model's threshold
        assert np.array_equal(out["contact"], pred.prob >= threshold)


def test_the_export_is_predicts_prediction_bit_for_bit(root: Path) -> None:
    ctx = _ctx(root)
    p = ctx.params
    try:
        model = load_model(root / "artifacts/models/aligned")
        sim = sim_source(*map(ctx.read, SIM_INPUTS))
        out = _open(root, "sim")
        assert out["attrs"]["variant"] == "aligned" and out["attrs"]["threshold"] == model.threshold
        assert len(out["frame"]) > CHUNK_FRAMES
        assert np.array_equal(
            out["episode_id"], np.sort(splits(sim, ctx.params)["test"])[:2]
        )  # the first test episodes
        pred = predict(
            model,
            sim.inputs(out["frame"]),
            ctx.rng("sim"),
            env_points=p.train.env_points,
            env_radius=p.train.env_radius,
            batch=p.fields.batch,
        )
        _assert_prediction(out, pred, model.threshold)

        m = ctx.read("measured")
        measured = {k: m.numpy(k) for k in MEASURED_KEYS}
        out = _open(root, "measured")
        assert np.array_equal(np.unique(out["episode"]), np.arange(len(measured["frame_offsets"]) - 1))
        assert np.all(out["frame_in_episode"] % 2 == 0) and np.all(out["frame_in_episode"][out["episode_start"]] == 0)
        markers = marker_calibration(ctx.read_json("calibration"), p.train)
        pred = predict(
            model,
            list(recording_inputs(measured, markers, out["frame"])),
            ctx.rng("measured"),
            env_points=p.train.env_points,
            env_radius=p.train.env_radius,
            batch=p.fields.batch,
        )
        _assert_prediction(out, pred, model.threshold)
    finally:
        ctx.unpin()


@pytest.mark.parametrize("side", ["sim", "measured"])
def test_geometry_parts_and_episode_rows_are_the_sources(root: Path, side: str) -> None:
    out = _open(root, side)
    parts = open_artifact(root / "artifacts/semantic/parts.zarr", PARTS)
    src = "artifacts/sim/dynamics.zarr" if side == "sim" else "artifacts/real/measured.zarr"
    import zarr

    g = zarr.open_group(str(root / src), mode="r")
    pose = g["tool_pose"][...][out["frame"]]
    world = place_points_per_frame(out["xyz_tool"].astype(np.float64), np.arange(len(pose)), pose)
    np.testing.assert_allclose(out["xyz_world"], world, atol=1e-6)
    assert np.array_equal(out["tool"], g["tool"][...][out["frame"]])
    assert np.array_equal(out["episode"], g["episode"][...][out["frame"]])
    assert np.array_equal(out["time"], g["t"][...][out["frame"]])
    prob = parts.numpy("sim_prob" if side == "sim" else "measured_prob")
    assert np.array_equal(out["part_prob"], prob[out["tool"]])
    np.testing.assert_allclose(out["part_prob"].sum(-1), 1.0, rtol=1e-5)
    assert out["attrs"]["part_names"] == parts.attrs["part_names"] and out["attrs"]["source"] == side
    for e, lo, hi in zip(out["episode_id"], out["episode_start"], out["episode_stop"], strict=True):
        assert np.all(out["episode"][lo:hi] == e)
    assert out["episode_start"][0] == 0 and out["episode_stop"][-1] == len(out["frame"])


def test_xarray_opens_it_with_named_dims(root: Path) -> None:
    ds = xr.open_zarr(root / "artifacts/fields/measured.zarr", consolidated=False)
    assert ds.xyz_world.dims == ("frame", "point", "xyz") and ds.part_prob.dims == ("frame", "point", "part")
    assert ds.contact.dtype == bool and ds.episode_start.dims == ("exported_episode",)
    assert "frame" in ds.indexes and ds.sizes["part"] == len(ds.attrs["part_names"])


def test_the_format_docs_example_runs(root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    block = re.findall(r"```python\n(.*?)```", (REPO / "docs/fields-format.md").read_text(), flags=re.S)[-1]
    (tmp_path / "artifacts").symlink_to(root / "artifacts")
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block, "docs/fields-format.md", "exec"), scope)  # the doc's own example, run as written
    assert scope["xyz"].shape == scope["force"].shape == (len(scope["part"]), 3)
    assert np.all(np.isin(scope["part"], scope["parts"]))


def test_semantic_parts_of_other_tools_exit_2(root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    r = tmp_path / "root"
    shutil.copytree(root, r, ignore=shutil.ignore_patterns(".locks"))
    import zarr

    g = zarr.open_group(str(r / "artifacts/semantic/parts.zarr"), mode="r+")
    for key, tools in (("sim_prob", "tool"), ("measured_prob", "measured_tool")):  # one point fewer, consistently
        bad = g[key][...][:, :-1]
        del g[key]
        g.create_array(key, data=bad, dimension_names=(tools, "point", "part"))
    monkeypatch.chdir(r)
    res = runner.invoke(app, ["run", "stage", "fields"])
    assert res.exit_code == 2, res.output
    assert "semantic_parts.sim_prob: expected shape" in res.output and "found (" in res.output
