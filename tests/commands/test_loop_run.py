"""`scf loop run` on a scripted world: the stages stubbed by a fake pipeline that writes what diagnose and
evaluate would from params.yaml, so each test takes seconds (its steps, its stop rule, the near-miss trial kept
or undone, its refusal of a workspace that is not the recorded state, its restore on a failure)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from commands import loop as loop_cmd
from commands import loop_run
from commands.cli import app
from pipeline.params import load_params
from report.loop import load_loop
from tests.commands.test_loop import write_frames
from tests.conftest import write_params

CANDIDATES = {"viscoelastic": {"g": 0.3, "tau_r": 0.2}, "hysteresis": {"c": 0.02}}


def _world(params_path: Path, hysteresis_f1: float) -> dict:
    """What the scripted world's diagnosis and evaluation give in the state of `params_path`: viscoelastic is
    accepted and the rest reference sized at first, then hysteresis is a near-miss; sim-only's true positives."""
    p = load_params(params_path)
    on = {e.name for e in p.sensor.effects}
    rest = p.train.tactile_reference == "rest"
    if "hysteresis" in on:
        return {"rmse": 90e-6, "accepted": [], "misses": [], "rest": False, "tp": hysteresis_f1 * 10}
    if "viscoelastic" in on:
        return {"rmse": 100e-6, "accepted": [], "misses": ["hysteresis"], "rest": not rest, "tp": 5.0 + rest}
    return {"rmse": 300e-6, "accepted": ["viscoelastic"], "misses": [], "rest": not rest, "tp": 2.0}


def _write(root: Path, w: dict, seed: int) -> None:
    d = root / "artifacts/diagnose"
    d.mkdir(parents=True, exist_ok=True)
    candidates = [
        {"name": n, "params": ps, "verdict": "accepted" if n in w["accepted"] else "rejected"}
        for n, ps in CANDIDATES.items()
    ]
    misses = [{"name": n, "params": CANDIDATES[n], "heldout_change_pct": -10.0, "why": "p 0.04"} for n in w["misses"]]
    doc = {
        "heldout_rmse": {"model": w["rmse"], "noise_floor": 2e-5, "final": w["rmse"]},
        "accepted": w["accepted"],
        "candidates": candidates,
        "near_misses": misses,
        "rest": {"remedy": {"train.tactile_reference": "rest"}} if w["rest"] else {},
    }
    (d / "diagnose.json").write_text(json.dumps(doc))
    write_frames(root, min(w["tp"] + 0.5 * seed, 9.0))  # another training seed: another run


class FakePipeline:
    """The DAG, a seed repeat's stages and `dvc checkout`, as the scripted world: each writes the artifacts of
    the params it runs at (checkout: the workspace's params.yaml, as dvc.lock's outputs would be)."""

    def __init__(self, root: Path, hysteresis_f1: float = 0.7, fail_when: str | None = None) -> None:
        self.root, self.hysteresis_f1, self.fail_when = root, hysteresis_f1, fail_when
        self.runs: list[list[str]] = []
        self.checkouts = 0

    def run_dag(self) -> None:
        on = [e.name for e in load_params(self.root / "params.yaml").sensor.effects]
        if self.fail_when in on:
            raise loop_run.StageFailed("scf run: expected every stage to succeed, found exit 1", 1)
        self.runs.append(on)
        self._write(self.root / "params.yaml")

    def run_stage(self, name: str, params_path: Path) -> list[Path]:
        if name == "evaluate":
            self._write(params_path)
        return []

    def checkout(self, stages: tuple[str, ...]) -> None:
        self.checkouts += 1
        self._write(self.root / "params.yaml")

    def _write(self, params_path: Path) -> None:
        _write(self.root, _world(params_path, self.hysteresis_f1), load_params(params_path).train.seed)


@pytest.fixture
def fake(workdir: Path, monkeypatch: pytest.MonkeyPatch) -> FakePipeline:
    import pipeline.context

    f = FakePipeline(workdir)
    (workdir / "dvc.yaml").write_text("stages: {}\n")
    (workdir / "dvc.lock").write_text("schema: '2.0'\n")
    monkeypatch.setattr(loop_run, "run_dag", f.run_dag)
    monkeypatch.setattr(loop_run, "stale_stages", lambda: [])
    monkeypatch.setattr(loop_run, "_checkout", f.checkout)
    monkeypatch.setattr(loop_cmd, "_checkout", f.checkout)
    monkeypatch.setattr(pipeline.context, "run_stage", f.run_stage)
    return f


def _names(root: Path) -> list[tuple[str, int]]:
    return [(s["name"], s["model"]["train_seed"]) for s in load_loop(root / "loop.json")["steps"]]


def test_the_loop_takes_diagnose_s_steps_in_order_at_every_seed_and_stops_when_nothing_is_new(
    workdir: Path, fake: FakePipeline
) -> None:
    res = CliRunner().invoke(app, ["loop", "run", "--no-try-near-misses", "--seed", "0", "--seed", "1"])
    assert res.exit_code == 0, res.output
    assert _names(workdir) == [
        ("0-start", 0),
        ("0-start", 1),
        ("1-viscoelastic+tactile_reference", 0),
        ("1-viscoelastic+tactile_reference", 1),
    ]
    assert fake.runs == [[], ["viscoelastic"], ["viscoelastic"]]  # step 0, step 1, then the report's rerun
    p = load_params(workdir / "params.yaml")
    assert [e.name for e in p.sensor.effects] == ["viscoelastic"] and p.train.tactile_reference == "rest"
    assert p.sensor.effects[0].params == CANDIDATES["viscoelastic"]  # diagnose's fitted params
    log = json.loads((workdir / "artifacts/loop-run.json").read_text())
    assert log["stopped"] == "nothing new" and [s["name"] for s in log["steps"]] == [
        "0-start",
        "1-viscoelastic+tactile_reference",
    ]
    assert (workdir / "artifacts/loop-run.html").read_text().startswith("<!DOCTYPE html>")
    assert "stopped (nothing new)" in res.output and "1-viscoelastic+tactile_reference" in res.output


def test_the_step_limit_stops_the_loop(workdir: Path, fake: FakePipeline) -> None:
    res = CliRunner().invoke(app, ["loop", "run", "--max-steps", "0"])
    assert res.exit_code == 0, res.output
    assert _names(workdir) == [("0-start", 0)] and "stopped (step limit)" in res.output
    res = CliRunner().invoke(app, ["loop", "run", "--max-steps", "1"])  # resumed at the recorded step 0
    assert res.exit_code == 0, res.output
    assert _names(workdir) == [("0-start", 0), ("1-viscoelastic+tactile_reference", 0)]
    assert json.loads((workdir / "artifacts/loop-run.json").read_text())["stopped"] == "step limit"


def test_a_near_miss_is_kept_when_the_error_falls_and_the_contact_field_improves(
    workdir: Path, fake: FakePipeline
) -> None:
    fake.hysteresis_f1 = 0.8  # sim-only 0.6 at step 1 → 0.8, aligned holds at 0.8, the RMSE 100 → 90 µm
    res = CliRunner().invoke(app, ["loop", "run"])
    assert res.exit_code == 0, res.output
    assert [n for n, _ in _names(workdir)] == ["0-start", "1-viscoelastic+tactile_reference", "2-try-hysteresis"]
    assert [e.name for e in load_params(workdir / "params.yaml").sensor.effects] == ["viscoelastic", "hysteresis"]
    log = json.loads((workdir / "artifacts/loop-run.json").read_text())
    assert log["steps"][-1]["kept"] and log["stopped"] == "nothing new"


def test_a_near_miss_that_costs_the_contact_field_is_dropped_and_undone(workdir: Path, fake: FakePipeline) -> None:
    fake.hysteresis_f1 = 0.4  # the markers improve (100 → 90 µm) but sim-only falls 0.6 → 0.4
    res = CliRunner().invoke(app, ["loop", "run"])
    assert res.exit_code == 0, res.output
    assert [n for n, _ in _names(workdir)] == ["0-start", "1-viscoelastic+tactile_reference"]
    assert [e.name for e in load_params(workdir / "params.yaml").sensor.effects] == ["viscoelastic"]
    log = json.loads((workdir / "artifacts/loop-run.json").read_text())
    tried = log["steps"][-1]
    assert tried["name"] == "2-try-hysteresis" and not tried["kept"] and "sim-only F1 0.600 → 0.400" in tried["why"]
    assert fake.checkouts == 1 and log["stopped"] == "nothing new"  # tried once, not again
    diag = json.loads((workdir / "artifacts/diagnose/diagnose.json").read_text())
    assert diag["heldout_rmse"]["model"] == 100e-6  # the outputs are step 1's again
    assert "no (undone)" in res.output


def test_a_workspace_that_is_not_the_last_recorded_step_is_refused(workdir: Path, fake: FakePipeline) -> None:
    assert CliRunner().invoke(app, ["loop", "run", "--max-steps", "0"]).exit_code == 0
    write_params(workdir / "params.yaml", {"train": {"tactile_reference": "rest"}})  # edited after the record
    before = (workdir / "loop.json").read_bytes()
    res = CliRunner().invoke(app, ["loop", "run"])
    assert res.exit_code == 2 and "step 0-start: expected the workspace in the step's state" in res.output
    assert fake.runs == [[], []] and (workdir / "loop.json").read_bytes() == before  # nothing ran, nothing written
    res = CliRunner().invoke(app, ["loop", "run", "--seed", "3"])
    assert res.exit_code == 2 and "expected params.yaml's train.seed 0 among the seeds" in res.output


def test_a_failure_mid_step_puts_the_workspace_back_at_the_last_recorded_step(
    workdir: Path, fake: FakePipeline
) -> None:
    fake.fail_when = "viscoelastic"  # step 1's pipeline run fails after its effect was added
    params_before = (workdir / "params.yaml").read_bytes()
    res = CliRunner().invoke(app, ["loop", "run"])
    assert res.exit_code == 1 and "expected every stage to succeed" in res.output
    assert (workdir / "params.yaml").read_bytes() == params_before
    assert _names(workdir) == [("0-start", 0)] and fake.checkouts == 1
    assert "restored" in res.output
    fake.fail_when = None  # the workspace is step 0 again: the loop resumes from it
    assert CliRunner().invoke(app, ["loop", "run", "--no-try-near-misses"]).exit_code == 0
    assert [n for n, _ in _names(workdir)] == ["0-start", "1-viscoelastic+tactile_reference"]
