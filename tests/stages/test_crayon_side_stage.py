"""Stage crayon-side on the tiny world: valid metrics and trials, the same bytes twice, unseen tips refused
when they are not unseen, a file feature source refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from commands.cli import app
from pipeline.context import run_stage
from tests.conftest import write_params

runner = CliRunner()
FAST = {
    "semantic": {"steps": 3, "batch": 2},
    "crayon_side": {"train_crayons": 1, "train_poses": 6, "trials": 4, "epochs": 2, "batch": 4, "hidden": 8},
}
SPLITS = ("seen", "sharp", "blunt", "unseen")


@pytest.fixture(scope="module")
def upstream(semantic_inputs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny inputs with the semantic stage run on them (a 3-step model: the test is of the stage, not of it)."""
    r = tmp_path_factory.mktemp("crayon-side") / "root"
    shutil.copytree(semantic_inputs / "artifacts", r / "artifacts", ignore=shutil.ignore_patterns(".locks"))
    write_params(r / "params.yaml", FAST)
    run_stage("semantic", "params.yaml", root=r)
    return r


def _root(upstream: Path, at: Path, *overrides: dict) -> Path:
    shutil.copytree(upstream / "artifacts", at / "artifacts", ignore=shutil.ignore_patterns(".locks", "crayon_side"))
    write_params(at / "params.yaml", FAST, *overrides)
    return at


def _files(base: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(base.iterdir())}


def test_the_stage_scores_both_policies_on_every_split_and_repeats_its_bytes(upstream: Path, tmp_path: Path) -> None:
    root = _root(upstream, tmp_path / "a")
    run_stage("crayon-side", "params.yaml", root=root)
    m = json.loads((root / "artifacts/crayon_side/metrics.json").read_text())
    assert m["train_scans"] == 6
    for split in SPLITS:
        s = m[split]
        assert s["trials"] == (8 if split == "unseen" else 4)
        for policy in ("semantic", "baseline", "field_rule"):
            r = s[policy]
            assert r["accuracy"] == pytest.approx(r["correct"] / s["trials"], abs=1e-6)
            assert 0.0 <= r["ci_lo"] <= r["accuracy"] <= r["ci_hi"] <= 1.0 and r["ci_lo"] < r["ci_hi"]
        assert 0.0 < s["fisher_p"] <= 1.0
    t = json.loads((root / "artifacts/crayon_side/trials.json").read_text())
    assert len(t["train_crayons"]) == 1 and t["scf"]["stage"] == "crayon-side"
    assert all(len(t[s]) == 4 for s in SPLITS[:3])
    assert all(0.018 <= row["dims"]["tip_length"] <= 0.028 for row in t["sharp"])  # the sharp split's tips
    assert all(0.6 <= row["dims"]["tip_radius_ratio"] <= 0.85 for row in t["blunt"])
    for split in SPLITS[:3]:  # the metrics count the trials' own outcomes
        assert sum(row["semantic"]["correct"] for row in t[split]) == m[split]["semantic"]["correct"]
        assert sum(row["baseline"]["correct"] for row in t[split]) == m[split]["baseline"]["correct"]
    first = _files(root / "artifacts/crayon_side")
    again = _root(upstream, tmp_path / "b")
    run_stage("crayon-side", "params.yaml", root=again)
    assert _files(again / "artifacts/crayon_side") == first


def test_unseen_tips_within_the_seen_ranges_exit_2(
    upstream: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root = _root(
        upstream,
        tmp_path / "r",
        {"crayon_side": {"blunt": {"tip_length": [0.01, 0.012], "tip_radius_ratio": [0.25, 0.3]}}},
    )
    monkeypatch.chdir(root)
    res = runner.invoke(app, ["run", "stage", "crayon-side"])
    assert res.exit_code == 2, res.output
    assert "crayon_side.blunt: expected a tip dimension range disjoint from tools.crayon's" in res.output
    assert "Traceback" not in res.output and not (root / "artifacts/crayon_side").exists()


def test_a_semantic_model_of_user_features_exits_2(
    upstream: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import zarr

    root = _root(upstream, tmp_path / "r")
    parts = zarr.open_group(str(root / "artifacts/semantic/parts.zarr"), mode="r+")
    parts.attrs["features"] = {"source": "file", "channels": 6, "path": "features.npz"}
    monkeypatch.chdir(root)
    res = runner.invoke(app, ["run", "stage", "crayon-side"])
    assert res.exit_code == 2, res.output
    assert "semantic.features.source: expected one of xyz, xyz+normals" in res.output, res.output
