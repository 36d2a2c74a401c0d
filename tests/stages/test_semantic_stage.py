"""Stage semantic on the tiny world: a valid, deterministic parts artifact, metrics, feature files, the oracle's
parts."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import zarr
from typer.testing import CliRunner

from commands.cli import app
from physics.world import _world_tools
from pipeline.context import run_stage
from pipeline.store import open_artifact
from schemas.oracle import ORACLE
from schemas.semantic import PARTS
from schemas.tools import TOOLS
from stages.worlds import load_world, world_services
from tests.conftest import REPO, write_params

runner = CliRunner()
FAST = {"semantic": {"steps": 3, "batch": 2}}


@pytest.fixture(scope="session")
def upstream(semantic_inputs: Path) -> Path:
    """A root with tools and measure run on the tiny config (the semantic stage's inputs)."""
    return semantic_inputs


@pytest.fixture
def root(upstream: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    r = tmp_path / "root"
    shutil.copytree(upstream / "artifacts", r / "artifacts", ignore=shutil.ignore_patterns(".locks"))
    write_params(r / "params.yaml", FAST)
    monkeypatch.chdir(r)
    return r


def _files(base: Path) -> dict[str, bytes]:
    return {p.relative_to(base).as_posix(): p.read_bytes() for p in sorted(base.rglob("*")) if p.is_file()}


def test_the_stage_writes_valid_masked_probabilities_and_repeats_its_bytes(root: Path, tmp_path: Path) -> None:
    run_stage("semantic", "params.yaml", root=root)
    tools = open_artifact(root / "artifacts/tools.zarr", TOOLS)
    parts = open_artifact(root / "artifacts/semantic/parts.zarr", PARTS)
    names, cats = tools.attrs["part_names"], tools.attrs["category_names"]
    assert parts.attrs["part_names"] == names and parts.attrs["features"]["source"] == "xyz"
    measured_cat = zarr.open_group(str(root / "artifacts/real/measured.zarr"), mode="r")["tool_category"][...]
    for prob, cat in ((parts.numpy("sim_prob"), tools.numpy("category")), (parts.numpy("measured_prob"), measured_cat)):
        np.testing.assert_allclose(prob.sum(-1), 1.0, rtol=1e-5)
        for i, c in enumerate(cat):
            foreign = [j for j, n in enumerate(names) if n not in tools.attrs["category_parts"][cats[c]]]
            assert np.all(prob[i][:, foreign] == 0.0)
    assert 0 < parts.numpy("held_out").sum() < len(tools.numpy("category"))
    m = json.loads((root / "artifacts/semantic/metrics.json").read_text())
    assert m["measured"]["available"] is True and m["measured"]["tools"] == len(measured_cat)
    assert m["sim_held_out"]["tools"] == int(parts.numpy("held_out").sum())
    assert all(0.0 <= m["measured"][cats[c]]["miou"] <= 1.0 for c in set(measured_cat.tolist()))
    first = _files(root / "artifacts/semantic")
    again = tmp_path / "again"
    shutil.copytree(root / "artifacts", again / "artifacts", ignore=shutil.ignore_patterns(".locks", "semantic"))
    write_params(again / "params.yaml", FAST)
    run_stage("semantic", "params.yaml", root=again)
    assert _files(again / "artifacts/semantic") == first


def test_without_an_oracle_the_measured_miou_is_unavailable(root: Path) -> None:
    zarr.open_group(str(root / "artifacts/real/oracle.zarr"), mode="r+").attrs["available"] = False
    run_stage("semantic", "params.yaml", root=root)
    m = json.loads((root / "artifacts/semantic/metrics.json").read_text())
    assert m["measured"]["available"] is False and m["measured"]["miou"] is None
    assert m["sim_held_out"]["miou"] is not None


def _feature_file(root: Path, sim_channels: int) -> Path:
    tools = zarr.open_group(str(root / "artifacts/tools.zarr"), mode="r")
    measured = zarr.open_group(str(root / "artifacts/real/measured.zarr"), mode="r")
    sim = np.concatenate([tools["points"][...], tools["normals"][...]], axis=-1)[..., :sim_channels]
    real = np.concatenate([measured["tool_points"][...], measured["tool_normals"][...]], axis=-1)[..., :sim_channels]
    path = root / "features.npz"
    np.savez(path, sim=sim, measured=real)
    return path


def test_a_user_feature_file_is_used(root: Path) -> None:
    _feature_file(root, 6)
    write_params(root / "params.yaml", FAST, {"semantic": {"features": {"source": "file", "path": "features.npz"}}})
    run_stage("semantic", "params.yaml", root=root)
    parts = open_artifact(root / "artifacts/semantic/parts.zarr", PARTS)
    assert parts.attrs["features"] == {"source": "file", "channels": 6, "path": "features.npz"}


def _bad_files(root: Path) -> dict[str, tuple[Path, str]]:
    """name -> (a bad feature file, the message it must give)."""
    t = _feature_file(root, 6)
    with np.load(t) as f:
        sim, real = f["sim"], f["measured"]
    n, p = real.shape[:2]
    cases = {
        "short": (
            {"sim": sim, "measured": real[:, :-1]},
            f"array measured: expected shape ({n}, {p}, 6) (tool, point, channel), found ({n}, {p - 1}, 6)",
        ),
        "channels": ({"sim": sim, "measured": real[..., :4]}, f"expected shape ({n}, {p}, 6)"),
        "missing": ({"sim": sim}, "array measured: expected it in"),
        "nan": ({"sim": np.where(sim > 0.01, np.nan, sim), "measured": real}, "array sim: expected finite values"),
    }
    out = {}
    for name, (arrays, message) in cases.items():
        path = root / f"{name}.npz"
        np.savez(path, **arrays)
        out[name] = (path, message)
    return out


@pytest.mark.parametrize("case", ["short", "channels", "missing", "nan", "absent"])
def test_a_bad_feature_file_exits_2_naming_the_field(root: Path, case: str) -> None:
    bad = _bad_files(root)
    path, message = bad[case] if case != "absent" else (root / "nowhere.npz", "found no file at")
    write_params(root / "params.yaml", FAST, {"semantic": {"features": {"source": "file", "path": str(path)}}})
    res = runner.invoke(app, ["run", "stage", "semantic"])
    assert res.exit_code == 2, res.output
    assert "semantic.features.path: " in res.output and message in res.output, res.output
    assert "Traceback" not in res.output
    assert not (root / "artifacts/semantic").exists()


def test_a_file_source_without_a_path_is_a_params_error(root: Path) -> None:
    write_params(root / "params.yaml", FAST, {"semantic": {"features": {"source": "file"}}})
    res = runner.invoke(app, ["run", "stage", "semantic"])
    assert res.exit_code == 2 and "semantic.features" in res.output and "path" in res.output, res.output


def test_the_oracle_parts_of_the_measured_tools_are_the_generators(upstream: Path) -> None:
    world = load_world("tiny", REPO)
    tools = _world_tools(world, world_services(world))
    oracle = open_artifact(upstream / "artifacts/real/oracle.zarr", ORACLE)
    got = oracle.numpy("tool_part")
    np.testing.assert_array_equal(got, np.stack([t.part for t in tools]))
    assert got.dtype == np.int8 and len(np.unique(got)) >= 4  # a scraper's three parts and a crayon's
