"""`scf seeds run / report`: runs kept per training seed, their spread and orderings over seeds, mismatches refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import zarr
from typer.testing import CliRunner

from commands.cli import app
from pipeline.params import load_params
from report.seeds import BEGIN, END
from schemas.variants import VARIANTS as ALL_VARIANTS

SPLITS = ["sim", "real_scraper", "real_crayon", "real_peeler"]
VARIANTS = ["aligned", "sim-only"]
FRAMES = 12  # 4 episodes x 3 frames, real scrapers only, against the oracle


def _frames(
    path: Path, aligned_tp: float, aligned_sq: float, frames: np.ndarray | None = None, near: bool = False
) -> None:
    """An evaluation's rows: aligned at F1 tp/10 and force nMSE aligned_sq (each frame: 10 truth points' worth
    of counts, gt_sq 1, one point), sim-only at F1 0.1 and nMSE 4."""
    frame = np.arange(FRAMES) if frames is None else frames
    rows: dict[str, list] = {k: [] for k in ("split", "variant", "frame", "episode", "counts", "counts_cal")}
    rows |= {k: [] for k in ("force_sq_err", "force_sq_err_oracle", "force_gt_sq", "points")}
    for vi, (tp, sq) in enumerate(((aligned_tp, aligned_sq), (1.0, 4.0))):
        for f in frame:
            rows["split"].append(1), rows["variant"].append(vi), rows["frame"].append(int(f))
            rows["episode"].append(int(f) // 3), rows["counts"].append([tp, 10.0 - tp, 10.0 - tp])
            rows["counts_cal"].append([tp, 10.0 - tp, 10.0 - tp]), rows["force_sq_err"].append(np.nan)
            rows["force_sq_err_oracle"].append(sq), rows["force_gt_sq"].append(1.0), rows["points"].append(1.0)
    if near:  # the near-surface cut: the first two frames of every episode
        rows["near_surface"] = [int(f % 3 < 2) for _ in range(2) for f in frame]
    g = zarr.open_group(str(path), mode="w")
    for k, v in rows.items():
        g.create_array(k, data=np.asarray(v))
    g.attrs.update({"split_names": SPLITS, "variant_names": VARIANTS})


def _run(runs: Path, seed: int, tp: float, sq: float, commit: str = "abc123", **kw) -> None:
    keep = runs / f"seed-{seed}"
    keep.mkdir(parents=True)
    _frames(keep / "frames.zarr", tp, sq, **kw)
    params = load_params(Path("params.yaml")).model_dump(mode="json")
    params["train"]["seed"] = seed
    params["evaluate"]["bootstrap"] = 200
    meta = {"seed": seed, "commit": commit, "params_file": "params/bench.yaml", "params": params}
    (keep / "run.json").write_text(json.dumps(meta))


def _three(workdir: Path) -> Path:
    runs = workdir / "runs"
    for seed, tp, sq in ((0, 6.0, 0.5), (1, 7.0, 1.0), (2, 8.0, 1.5)):
        _run(runs, seed, tp, sq)
    return runs


def test_the_report_gives_each_variant_s_mean_sd_and_range_over_the_seeds(workdir: Path) -> None:
    runs = _three(workdir)
    doc = workdir / "bench.md"
    doc.write_text(f"# Bench\n\nabove\n{BEGIN}\nold tables\n{END}\nbelow\n")
    res = CliRunner().invoke(app, ["seeds", "report", "--runs", str(runs), "--into", str(doc), "--out", "t.md"])
    assert res.exit_code == 0, res.output
    text = doc.read_text()
    assert "old tables" not in text and text.startswith("# Bench\n\nabove\n") and text.endswith(f"{END}\nbelow\n")
    table = (workdir / "t.md").read_text()
    assert table.strip() in text
    assert "commit `abc123`, params `params/bench.yaml`" in table and "3 training seeds (0, 1, 2)" in table
    f1, f1_cal, nmse = "0.700 ± 0.100 [0.600, 0.800]", "0.700 ± 0.100 [0.600, 0.800]", "1.000 ± 0.500 [0.500, 1.500]"
    assert f"| aligned | {f1} | {f1_cal} | {nmse} | 3 |" in table
    same = "0.100 ± 0.000 [0.100, 0.100]"
    assert f"| sim-only | {same} | {same} | 4.000 ± 0.000 [4.000, 4.000] | 3 |" in table
    assert "near-surface frames" not in table  # these rows carry no near-surface cut
    # aligned ≫ sim-only on real scrapers: +0.6 at every seed, so over seeds × episodes it holds
    row = next(line for line in table.splitlines() if line.startswith("| aligned ≫ sim-only on real scrapers"))
    assert row.endswith("| holds |") and "+0.600" in row
    assert "orderings judged hold" in table


def test_runs_with_the_near_surface_cut_are_judged_there_too(workdir: Path) -> None:
    runs = workdir / "runs"
    for seed, tp in ((0, 6.0), (1, 7.0), (2, 8.0)):
        _run(runs, seed, tp, 1.0, near=True)
    res = CliRunner().invoke(app, ["seeds", "report", "--runs", str(runs), "--out", "t.md"])
    assert res.exit_code == 0, res.output
    table = (workdir / "t.md").read_text()
    assert "Where only touch can tell: the near-surface frames" in table
    # the fakes have no no-tactile or real-only model: each contrast is listed, and n/a
    row = next(line for line in table.splitlines() if line.startswith("| aligned > no-tactile on the near-surface"))
    assert row.endswith("| n/a |")


def test_runs_on_other_frames_or_another_commit_are_refused(workdir: Path) -> None:
    runs = _three(workdir)
    _run(runs, 3, 7.0, 1.0, frames=np.arange(1, FRAMES + 1))
    res = CliRunner().invoke(app, ["seeds", "report", "--runs", str(runs), "--out", "t.md"])
    assert res.exit_code == 2 and "seed-3: real_scraper: frame (row 0): expected 0" in res.output
    assert "found 1" in res.output and not (workdir / "t.md").exists()
    (runs / "seed-3/run.json").unlink()
    _run(runs, 4, 7.0, 1.0, frames=np.arange(9))
    res = CliRunner().invoke(app, ["seeds", "report", "--runs", str(runs), "--out", "t.md"])
    assert res.exit_code == 2 and "seed-4: real_scraper: frames: expected 12" in res.output and "found 9" in res.output
    (runs / "seed-4/run.json").unlink()
    _run(runs, 5, 7.0, 1.0, commit="def456")
    res = CliRunner().invoke(app, ["seeds", "report", "--runs", str(runs), "--out", "t.md"])
    assert res.exit_code == 2 and "commit: expected seed-0's (abc123), found another (def456)" in res.output


def test_a_file_without_the_markers_is_refused(workdir: Path) -> None:
    runs = _three(workdir)
    (workdir / "bench.md").write_text("# no markers\n")
    res = CliRunner().invoke(app, ["seeds", "report", "--runs", str(runs), "--into", "bench.md"])
    assert res.exit_code == 2 and "expected the markers" in res.output
    assert (workdir / "bench.md").read_text() == "# no markers\n"


def _fake_stages(
    monkeypatch, calls: list[tuple[str, int]], effect=lambda name, seed: None, fresh: bool = False
) -> None:
    """The scheduler's stage runner replaced: each stage recorded (name, train.seed) and `effect` run in-process
    when it starts, then a child that exits 0 (a failing one for a stage `effect` returns a code for); DVC finds
    the workspace's stages unchanged where `fresh`, else all changed."""
    import subprocess
    import sys

    from pipeline import scheduler

    def runner(env, params):
        def run(name: str, workers: int) -> subprocess.Popen[str]:
            seed = load_params(params).train.seed
            calls.append((name, seed))
            code = effect(name, seed) or 0
            cmd = [sys.executable, "-c", f"print('stage {name}'); raise SystemExit({code})"]
            return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

        return run

    monkeypatch.setattr(scheduler, "scf_stage_runner", runner)
    monkeypatch.setattr(scheduler, "dvc_changed", lambda dvc, env, names: set() if fresh else set(names))


def test_seeds_run_retrains_every_variant_keeps_each_run_and_restores(workdir: Path, monkeypatch) -> None:
    from commands import loop as loop_cmd
    from commands import seeds as seeds_cmd

    calls: list[tuple[str, int]] = []

    def evaluate(name: str, seed: int) -> None:
        if name == "evaluate":  # seed 9 scores other frames: another frame count, as after an edited params
            frames = np.arange(9) if seed == 9 else None
            _frames(workdir / "artifacts/eval/frames.zarr", 5.0 + seed, 1.0, frames=frames)
            (workdir / "artifacts/eval/metrics.json").write_text('{"real_scraper.frames": 12}\n')

    restored: list[tuple[str, ...]] = []
    _fake_stages(monkeypatch, calls, evaluate)
    monkeypatch.setattr(loop_cmd, "_checkout", restored.append)
    (workdir / "dvc.lock").write_text("schema: '2.0'\n")
    runner = CliRunner()
    res = runner.invoke(app, ["seeds", "run", "--seed", "0", "--seed", "2", "--runs", "runs", "--jobs", "2"])
    assert res.exit_code == 0, res.output
    for s, half in zip((0, 2), (calls[: len(calls) // 2], calls[len(calls) // 2 :]), strict=True):
        names = [n for n, seed in half if seed == s]
        assert sorted(names) == sorted(seeds_cmd.STAGES) and len(half) == len(names)  # every stage, once per seed
        assert names.index("train@sim-only") < names.index("train@aligned")  # aligned starts from sim-only
        assert names[-1] == "evaluate"  # after every model
    assert set(seeds_cmd.STAGES) == {f"train@{v}" for v in ALL_VARIANTS} | {"evaluate"}
    assert restored == [seeds_cmd.STAGES]
    meta = json.loads((workdir / "runs/seed-2/run.json").read_text())
    assert meta["seed"] == 2 and meta["params"]["train"]["seed"] == 2 and meta["params_file"] == "params.yaml"
    assert (workdir / "runs/seed-2/metrics.json").is_file() and (workdir / "runs/seed-2/frames.zarr").is_dir()
    restored.clear()
    res = runner.invoke(app, ["seeds", "run", "--seed", "9", "--runs", "runs"])
    assert res.exit_code == 2 and "frames: expected 12" in res.output and "not kept" in res.output
    assert not (workdir / "runs/seed-9").exists() and restored == [seeds_cmd.STAGES]


def test_a_seed_the_workspace_already_is_kept_without_retraining(workdir: Path, monkeypatch) -> None:
    from commands import loop as loop_cmd

    calls: list[tuple[str, int]] = []
    _fake_stages(monkeypatch, calls, fresh=True)
    monkeypatch.setattr(loop_cmd, "_checkout", lambda stages: None)
    _frames(workdir / "artifacts/eval/frames.zarr", 6.0, 1.0)  # the run `scf run` made, at params.yaml's seed
    (workdir / "artifacts/eval/metrics.json").write_text('{"real_scraper.frames": 12}\n')
    (workdir / "dvc.lock").write_text("schema: '2.0'\n")
    assert load_params(workdir / "params.yaml").train.seed == 0
    res = CliRunner().invoke(app, ["seeds", "run", "--seed", "0", "--seed", "1", "--runs", "runs"])
    assert res.exit_code == 0, res.output
    assert {seed for _, seed in calls} == {1}  # seed 0 not trained again; seed 1 (not the workspace's) is
    assert "kept" in res.output and (workdir / "runs/seed-0/frames.zarr").is_dir()
    assert json.loads((workdir / "runs/seed-0/run.json").read_text())["params"]["train"]["seed"] == 0


def test_seeds_run_refuses_before_training_when_the_kept_runs_are_of_another_commit(workdir: Path, monkeypatch) -> None:
    _three(workdir)  # commit abc123: not this checkout's
    calls: list[tuple[str, int]] = []
    _fake_stages(monkeypatch, calls)
    res = CliRunner().invoke(app, ["seeds", "run", "--seed", "3", "--runs", "runs", "--no-restore"])
    assert res.exit_code == 2 and "this run: commit: expected runs/seed-0's (abc123)" in res.output and not calls


def test_a_failed_stage_stops_the_seeds_run_with_one_error_and_keeps_nothing(workdir: Path, monkeypatch) -> None:
    from commands import loop as loop_cmd

    calls: list[tuple[str, int]] = []
    _fake_stages(monkeypatch, calls, lambda name, seed: 3 if name == "train@sim-only" else None)
    monkeypatch.setattr(loop_cmd, "_checkout", lambda stages: None)
    res = CliRunner().invoke(app, ["seeds", "run", "--seed", "1", "--runs", "runs", "--jobs", "1"])
    assert res.exit_code == 2 and "train.seed 1: a stage failed (exit 3)" in res.output, res.output
    assert ("train@aligned", 1) not in calls and ("evaluate", 1) not in calls  # nothing downstream started
    assert not (workdir / "runs/seed-1").exists()
