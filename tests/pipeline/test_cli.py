"""The `scf` CLI through typer's runner: stages, run stage, show, params errors, dvc sync."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from commands.cli import app
from pipeline.registry import STAGES
from tests.conftest import REPO

runner = CliRunner()


def test_stages_lists_every_registered_stage() -> None:
    res = runner.invoke(app, ["stages"], env={"COLUMNS": "200"})
    assert res.exit_code == 0
    for s in STAGES:
        assert s.name in res.output


def test_run_stage_then_show(workdir: Path) -> None:
    res = runner.invoke(app, ["run", "stage", "tools"])
    assert res.exit_code == 0, res.output
    assert "artifacts/tools.zarr" in res.output
    res = runner.invoke(app, ["show", "artifacts/tools.zarr"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    for needle in ("points", "(3, 256, 3)", "float32", "tool, point, xyz", '"stage": "tools"', "package_version"):
        assert needle in res.output


@pytest.mark.parametrize(
    ("yaml", "expected"),
    [
        ("tools:\n  per_category: 5000\n", "tools.per_category: expected 1 ≤ value ≤ 1000"),
        ("tools:\n  per_categroy: 2\n", "tools.per_categroy: unknown key (allowed here: per_category"),
        (
            "tools:\n  scraper:\n    blade_width: [0.5, 0.6]\n",
            "tools.scraper.blade_width: expected 0.02 ≤ low ≤ high ≤ 0.2 (m), found [0.5, 0.6]",
        ),
        ("tools: [1, 2\n", "not valid YAML"),
        ("sede: 1\n", "sede: unknown key"),
    ],
)
def test_bad_params_one_clear_message_exit_2_nothing_written(workdir: Path, yaml: str, expected: str) -> None:
    (workdir / "bad.yaml").write_text(yaml)
    res = runner.invoke(app, ["run", "stage", "tools", "--params", "bad.yaml"])
    assert res.exit_code == 2
    assert expected in res.output
    assert "Traceback" not in res.output
    assert not (workdir / "artifacts" / "tools.zarr").exists()
    assert not list((workdir / "artifacts").glob(".tmp-*")) if (workdir / "artifacts").exists() else True


def test_unknown_stage_and_missing_params_file(workdir: Path) -> None:
    res = runner.invoke(app, ["run", "stage", "nope"])
    assert res.exit_code == 2 and "unknown stage 'nope'; known stages: tools" in res.output
    res = runner.invoke(app, ["run", "stage", "tools", "--params", "missing.yaml"])
    assert res.exit_code == 2 and "params file not found" in res.output


def test_show_refuses_a_non_artifact(workdir: Path) -> None:
    res = runner.invoke(app, ["show", "params.yaml"])
    assert res.exit_code == 2 and "not a zarr v3 artifact" in res.output


def test_dvc_sync_check_passes_on_main(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(REPO)
    res = runner.invoke(app, ["dvc", "sync", "--check"])
    assert res.exit_code == 0, res.output


def test_dvc_sync_check_fails_on_drift_and_sync_repairs(tmp_path: Path) -> None:
    stale = tmp_path / "dvc.yaml"
    stale.write_text((REPO / "dvc.yaml").read_text().replace("physics/tools.py", "physics/gone.py"))
    res = runner.invoke(app, ["dvc", "sync", "--check", "--file", str(stale)])
    assert res.exit_code == 1 and "physics/gone.py" in res.output
    assert runner.invoke(app, ["dvc", "sync", "--file", str(stale)]).exit_code == 0
    assert stale.read_text() == (REPO / "dvc.yaml").read_text()


def test_run_with_params_validates_then_becomes_params_yaml(workdir: Path) -> None:
    """`scf run --params FILE`: a bad FILE exits 2 naming the field and leaves params.yaml byte for byte; a good
    one becomes params.yaml (what DVC tracks)."""
    from pipeline.cli import _use_params

    (workdir / "dvc.yaml").write_text("stages: {}\n")
    before = (workdir / "params.yaml").read_bytes()
    (workdir / "bad.yaml").write_text("tools:\n  per_category: 5000\n")
    res = runner.invoke(app, ["run", "--params", "bad.yaml", "--jobs", "1"])
    assert res.exit_code == 2 and "tools.per_category: expected 1 ≤ value ≤ 1000" in res.output, res.output
    assert (workdir / "params.yaml").read_bytes() == before
    good = before.replace(b"threads: 1", b"threads: 2")
    assert good != before
    (workdir / "good.yaml").write_bytes(good)
    _use_params(Path("good.yaml"))
    assert (workdir / "params.yaml").read_bytes() == good
    assert not list(workdir.glob(".params.yaml.*"))  # no temporary file left beside it
    # a file that leaves sections out gets them at their defaults: DVC needs every stage's section
    (workdir / "part.yaml").write_text("seed: 3\n")
    _use_params(Path("part.yaml"))
    from pipeline.params import load_params, read_yaml
    from schemas.params import Params

    written = read_yaml(workdir / "params.yaml")
    assert set(written) == set(Params.model_fields) and written["seed"] == 3
    assert load_params(workdir / "params.yaml") == Params(seed=3)
