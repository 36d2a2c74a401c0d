"""Stage `diagnose` on a small world with the default world's hidden effects: the contract, the plots, the
loop (`scf effects add` → replay → diagnose: the error falls), and the same bytes under another scheduler."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from ruamel.yaml import YAML
from typer.testing import CliRunner

from commands.cli import app
from physics.sensor_state import COVARIATE_NAMES
from pipeline.context import run_stage
from tests.conftest import REPO, _synchronous, write_params

CONTRACT = {"heldout_rmse", "candidates", "accepted", "ambiguous", "unexplained", "where"}


def _world(root: Path) -> Path:
    """worlds/tiny.yaml with three episodes per tool and height: nine episodes, enough to cross-validate."""
    yaml = YAML(typ="safe")
    doc = yaml.load((REPO / "worlds" / "tiny.yaml").read_text())
    doc["name"] = "tiny-nine"
    doc["episodes"] = {c: {**e, "per_height": 3} for c, e in doc["episodes"].items()}
    path = root / "world.yaml"
    with path.open("w") as fh:
        yaml.dump(doc, fh)
    return path


@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory: pytest.TempPathFactory, tiny_pipeline: Path) -> Path:
    root = tmp_path_factory.mktemp("diagnose")
    # the simulator's side (the rest and geometry checks' reference) is the tiny config's, whatever the world
    for rel in ("tools.zarr", "sim/dynamics.zarr", "sim/tactile.zarr"):
        shutil.copytree(tiny_pipeline / "artifacts" / rel, root / "artifacts" / rel)
    params = root / "params.yaml"
    # a lighter search than the defaults (fewer steps, evaluations, resamples): the stage's contract, not the
    # engine's power, is what this file tests (tests/diagnose holds the engine's acceptance)
    light = {"diagnose": {"max_steps": 2, "max_evals": 20, "bootstrap": 200}}
    write_params(params, {"measure": {"world": str(_world(root))}}, light)
    params.write_text("# my notes on this config\n" + params.read_text())
    with _synchronous():
        for stage in ("measure", "calibrate", "replay", "diagnose"):
            run_stage(stage, "params.yaml", root=root)
    return root


def _diagnosis(root: Path) -> dict:
    return json.loads((root / "artifacts/diagnose/diagnose.json").read_text())


def test_contract_and_plots(diagnosed: Path) -> None:
    d = _diagnosis(diagnosed)
    assert CONTRACT <= set(d)
    h = d["heldout_rmse"]
    assert h["model"] > 2 * h["noise_floor"] > 0
    assert d["accepted"][0] == "viscoelastic"  # the stronger of the two hidden effects
    assert d["candidates"][0]["name"] == "viscoelastic" and d["candidates"][0]["verdict"] == "accepted"
    for c in d["candidates"]:
        assert set(c) >= {"name", "params", "heldout_gain", "gain_ci", "p_value", "verdict"}
        assert c["verdict"] in {"accepted", "rejected", "ambiguous"}
        assert c["gain_ci"][0] <= c["gain_ci"][1]
    assert set(d["where"]) == set(COVARIATE_NAMES) | {"episode"}
    for rows in d["where"].values():
        assert all(lo <= hi and rmse >= 0 for lo, hi, rmse in rows)
    assert isinstance(d["unexplained"]["flag"], bool)
    assert sorted(d["order"]) == sorted(d["accepted"])  # nothing on in the model: the chain is what was accepted
    assert d["pads"]["spread"] is not None  # the replay's pads are the model's; the rig's a nuisance per episode
    # what no sensor effect models: the tiny world is the simulator's up to its hidden sensor effects, whole scans
    assert set(d["rest"]["statistics"]) == {"depth", "shear_x", "shear_y"} and isinstance(d["rest"]["flag"], bool)
    assert d["in_hand_drift"] == {"fitted": False, "remedy": {}}
    assert d["geometry"]["scan"]["one_sided_share"] == 0.0 and "train.geometry.one_sided" not in d["geometry"]["remedy"]
    metrics = json.loads((diagnosed / "artifacts/diagnose/metrics.json").read_text())
    assert all(isinstance(v, float) for v in metrics.values()) and "scf" not in metrics
    plots = diagnosed / "artifacts/diagnose/plots"
    for name in ("where", "grid", "steps"):
        assert (plots / f"{name}.html").is_file() and (plots / f"{name}.json").is_file()
    assert list(plots.glob("quiver-*.html"))


def test_effects_add_then_rerun_lowers_the_error(diagnosed: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = diagnosed.parent / "loop"
    shutil.copytree(diagnosed, root)
    monkeypatch.chdir(root)
    before = _diagnosis(root)
    res = CliRunner().invoke(app, ["effects", "add", "viscoelastic"])
    assert res.exit_code == 0, res.output
    text = (root / "params.yaml").read_text()
    assert text.startswith("# my notes on this config\n")  # comments survive the edit
    effects = YAML(typ="safe").load(text)["sensor"]["effects"]
    assert [e["name"] for e in effects] == ["viscoelastic"]
    fitted = before["candidates"][0]["params"]
    assert effects[0]["params"] == pytest.approx(fitted, rel=1e-5)
    with _synchronous():
        run_stage("replay", "params.yaml", root=root)
        run_stage("diagnose", "params.yaml", root=root)
    after = _diagnosis(root)
    assert after["heldout_rmse"]["model"] < 0.6 * before["heldout_rmse"]["model"]
    assert "viscoelastic" not in {c["name"] for c in after["candidates"]}

    res = CliRunner().invoke(app, ["effects", "add", "no-such-effect"])
    assert res.exit_code == 2 and "no candidate 'no-such-effect'" in res.output
    res = CliRunner().invoke(app, ["effects", "remove", "viscoelastic"])
    assert res.exit_code == 0
    assert YAML(typ="safe").load((root / "params.yaml").read_text())["sensor"]["effects"] == []


def test_same_bytes_under_the_process_scheduler(diagnosed: Path) -> None:
    root = diagnosed.parent / "processes"
    shutil.copytree(diagnosed, root)
    old = os.environ.get("SCF_DASK_ADDRESS")
    os.environ["SCF_DASK_ADDRESS"] = ""
    try:
        run_stage("diagnose", "params.yaml", root=root)
    finally:
        os.environ["SCF_DASK_ADDRESS"] = old or "sync"
    for name in ("diagnose.json", "metrics.json", "steps.json"):
        assert (root / "artifacts/diagnose" / name).read_bytes() == (
            diagnosed / "artifacts/diagnose" / name
        ).read_bytes()


def test_three_episodes_cross_validate_leave_one_out(tiny_pipeline: Path, tmp_path: Path) -> None:
    root = tmp_path / "few"
    shutil.copytree(tiny_pipeline, root)
    with _synchronous():
        run_stage("replay", "params.yaml", root=root)
        run_stage("diagnose", "params.yaml", root=root)
    assert _diagnosis(root)["folds"] == 3
