"""`scf loop record / show` and the report's loop panel: the steps kept, compared paired, recovery computed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import zarr
from typer.testing import CliRunner

from commands.cli import app
from report.loop import common_seeds, load_loop, markdown, step_table
from tests.conftest import write_params

SPLITS = ["sim", "real_scraper", "real_crayon", "real_peeler"]
VARIANTS = ["aligned", "sim-only", "real-only"]


def _artifacts(root: Path, sim_only_tp: float, rmse: float) -> None:
    """A diagnosis and an evaluation's frames: 4 episodes x 3 frames per real split; aligned at F1 0.8."""
    (root / "artifacts/diagnose").mkdir(parents=True, exist_ok=True)
    (root / "artifacts/diagnose/diagnose.json").write_text(
        json.dumps(
            {
                "heldout_rmse": {"model": rmse, "noise_floor": 2e-5, "final": rmse},
                "accepted": ["gain"],
                "rest": {"remedy": {"train.tactile_reference": "rest"}},
            }
        )
    )
    write_frames(root, sim_only_tp)


def write_frames(root: Path, sim_only_tp: float) -> None:
    """An evaluation's frames: 4 episodes x 3 frames per real split, 10 points each; aligned at F1 0.8."""
    rows: dict[str, list] = {k: [] for k in ("split", "variant", "frame", "episode", "counts")}
    for si in (1, 2):
        for vi, tp in ((0, 8.0), (1, sim_only_tp)):
            for f in range(12):
                rows["split"].append(si), rows["variant"].append(vi), rows["frame"].append(f)
                rows["episode"].append(f // 3), rows["counts"].append([tp, 10.0 - tp, 10.0 - tp])
    g = zarr.open_group(str(root / "artifacts/eval/frames.zarr"), mode="w")
    for k, v in rows.items():
        g.create_array(k, data=np.asarray(v))
    g.attrs.update({"split_names": SPLITS, "variant_names": VARIANTS})


def test_loop_records_steps_and_shows_the_recovery_of_sim_only_s_gap(workdir: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["loop", "show"])
    assert res.exit_code == 2 and "no steps yet" in res.output
    _artifacts(workdir, sim_only_tp=2.0, rmse=3e-4)  # sim-only F1 0.2
    assert runner.invoke(app, ["loop", "record", "0-baseline"]).exit_code == 0
    _artifacts(workdir, sim_only_tp=5.0, rmse=1e-4)  # F1 0.5: half of the gap to aligned's 0.8
    res = runner.invoke(app, ["loop", "record", "1-effects", "--note", "gain added"])
    assert res.exit_code == 0, res.output
    steps = load_loop(workdir / "loop.json")["steps"]
    assert [s["name"] for s in steps] == ["0-baseline", "1-effects"] and steps[1]["note"] == "gain added"
    assert steps[0]["diagnose"]["remedies"] == {"rest": {"train.tactile_reference": "rest"}}
    rows = step_table(steps)
    scr = rows[1]["real_scraper"]["sim-only"]
    assert scr["f1"] == 0.5 and abs(scr["recovery"] - 0.5) < 1e-12
    assert rows[0]["real_scraper"]["aligned"]["f1"] == 0.8
    table = markdown(rows)
    assert table[0].startswith("| step | training seeds | marker RMSE (× floor) | real scrapers: sim-only F1 |")
    assert table[3].startswith("| 1-effects | 0 | 100.0 µm (5.0×) | 0.500 [0.500, 0.500] |")
    assert "| 0.800 [0.800, 0.800] | 0.500 [0.500, 0.500] | +0.000 [+0.000, +0.000] |" in table[3]
    res = runner.invoke(app, ["loop", "show", "--markdown"])
    assert res.exit_code == 0 and "1-effects" in res.output
    assert runner.invoke(app, ["loop", "record", "0-baseline"]).exit_code == 0  # the same name and seed replace,
    assert [s["name"] for s in load_loop(workdir / "loop.json")["steps"]] == ["0-baseline", "1-effects"]  # in place


def test_a_step_recorded_at_another_training_seed_is_a_repeat_averaged_with_its_runs(workdir: Path) -> None:
    runner = CliRunner()
    _artifacts(workdir, sim_only_tp=2.0, rmse=3e-4)  # step 0: sim-only 0.2, aligned 0.8
    assert runner.invoke(app, ["loop", "record", "0-baseline"]).exit_code == 0
    _artifacts(workdir, sim_only_tp=5.0, rmse=1e-4)  # step 1 at seed 0: sim-only 0.5
    assert runner.invoke(app, ["loop", "record", "1-effects"]).exit_code == 0
    write_params(workdir / "params.yaml", {"train": {"seed": 1}})
    _artifacts(workdir, sim_only_tp=7.0, rmse=1e-4)  # step 1 at seed 1: sim-only 0.7
    res = runner.invoke(app, ["loop", "record", "1-effects"])
    assert res.exit_code == 0 and "2 run(s) of this step" in res.output, res.output
    steps = load_loop(workdir / "loop.json")["steps"]
    assert [(s["name"], s["model"]["train_seed"]) for s in steps] == [
        ("0-baseline", 0),
        ("1-effects", 0),
        ("1-effects", 1),
    ]
    rows = step_table(steps)  # the baseline has seed 0 only: step 1 is compared at seed 0, its seed 1 named
    assert [(r["seeds"], r["left_out"]) for r in rows] == [([0], []), ([0], [1])]
    assert rows[1]["real_scraper"]["sim-only"]["runs"] == 1 and rows[1]["real_scraper"]["sim-only"]["f1"] == 0.5
    assert markdown(rows)[3].startswith("| 1-effects | 0 (1 left out: not in every step) |")
    _artifacts(workdir, sim_only_tp=2.0, rmse=3e-4)  # the baseline repeated at seed 1: both steps at 0 and 1
    assert runner.invoke(app, ["loop", "record", "0-baseline"]).exit_code == 0
    rows = step_table(load_loop(workdir / "loop.json")["steps"])
    assert [(r["seeds"], r["left_out"]) for r in rows] == [([0, 1], []), ([0, 1], [])]
    scr = rows[1]["real_scraper"]["sim-only"]
    assert scr["runs"] == 2 and abs(scr["f1"] - 0.6) < 1e-12 and abs(scr["recovery"] - 2 / 3) < 1e-12
    lo, hi = scr["f1_ci"]  # the runs resampled: the interval spans the two runs' F1s, not one value
    assert 0.5 <= lo < 0.6 < hi <= 0.7
    assert markdown(rows)[3].startswith("| 1-effects | 0, 1 |")
    from stages.report import loop_section  # the report's panel: the same table, and the runs' note

    title, html = loop_section(rows)
    assert "diagnose loop" in title and "<td>0, 1</td>" in html and "resample the runs" in html
    assert step_table([]) == [] and common_seeds([]) == ([], [])
    from report.headline import diagnose_sentence  # the first screen's sentence: the error and F1 per step

    d = {"heldout_rmse": {"model": 2e-4, "noise_floor": 5e-5, "final": 1e-4}, "accepted": [], "steps": []}
    assert (
        "The loop</b> (loop.json): 0-baseline 300.0 µm → 1-effects 100.0 µm; sim-only's real-scraper F1 "
        f"{rows[0]['real_scraper']['sim-only']['f1']:.2f} → 0.60." in diagnose_sentence(d, rows)
    )


def test_a_broken_loop_file_is_one_clear_error(workdir: Path) -> None:
    (workdir / "loop.json").write_text('{"step": 1}')
    res = CliRunner().invoke(app, ["loop", "show"])
    assert res.exit_code == 2 and "loop.json: expected a loop file with a `steps` list" in res.output


def test_loop_repeat_retrains_at_each_seed_records_the_runs_and_restores(workdir: Path, monkeypatch) -> None:
    import pipeline.context
    from commands import loop as loop_cmd
    from pipeline.params import load_params

    calls: list[tuple[str, int]] = []

    def fake_run_stage(name: str, params_path: Path) -> list[Path]:
        seed = load_params(params_path).train.seed
        calls.append((name, seed))
        if name == "evaluate":  # what the retrained sim-only scores at this seed
            _artifacts(workdir, sim_only_tp={1: 4.0, 2: 6.0}[seed], rmse=1e-4)
        return []

    restored: list[tuple[str, ...]] = []
    monkeypatch.setattr(pipeline.context, "run_stage", fake_run_stage)
    monkeypatch.setattr(loop_cmd, "_checkout", restored.append)
    runner = CliRunner()
    res = runner.invoke(app, ["loop", "repeat", "1-effects", "--seed", "1"])
    assert res.exit_code == 2 and "expected a step recorded in loop.json" in res.output and not calls
    _artifacts(workdir, sim_only_tp=5.0, rmse=1e-4)
    assert runner.invoke(app, ["loop", "record", "1-effects"]).exit_code == 0
    res = runner.invoke(app, ["loop", "repeat", "1-effects", "--seed", "0"])
    assert res.exit_code == 2 and "other than params.yaml's train.seed 0, found 0" in res.output
    write_params(workdir / "params.yaml", {"train": {"tactile_reference": "rest"}})  # another step's state
    res = runner.invoke(app, ["loop", "repeat", "1-effects", "--seed", "1"])
    assert res.exit_code == 2 and "expected the workspace in the step's state" in res.output and not calls
    write_params(workdir / "params.yaml")
    (workdir / "dvc.lock").write_text("schema: '2.0'\n")
    res = runner.invoke(app, ["loop", "repeat", "1-effects", "--seed", "1", "--seed", "2"])
    assert res.exit_code == 0, res.output
    assert calls == [(n, s) for s in (1, 2) for n in loop_cmd.REPEAT_STAGES]
    assert restored == [loop_cmd.REPEAT_STAGES]
    assert load_params(workdir / "params.yaml").train.seed == 0  # the workspace's params untouched
    steps = load_loop(workdir / "loop.json")["steps"]
    assert [s["model"]["train_seed"] for s in steps] == [0, 1, 2]
    f1 = step_table(steps)[0]["real_scraper"]["sim-only"]
    assert f1["runs"] == 3 and abs(f1["f1"] - 0.5) < 1e-12  # the mean of 0.5, 0.4 and 0.6


def test_a_seed_repeat_in_another_state_is_refused(workdir: Path) -> None:
    """A step's runs at other seeds must be made in its state: a repeat after the workspace moved on is refused."""
    runner = CliRunner()
    _artifacts(workdir, sim_only_tp=2.0, rmse=3e-4)
    assert runner.invoke(app, ["loop", "record", "0-baseline"]).exit_code == 0
    write_params(workdir / "params.yaml", {"train": {"seed": 1}})
    _artifacts(workdir, sim_only_tp=2.0, rmse=1e-4)  # another diagnosis: the next step's state
    res = runner.invoke(app, ["loop", "record", "0-baseline"])
    assert res.exit_code == 2 and "step 0-baseline: expected the workspace in the state its runs at" in res.output
    assert [s["model"]["train_seed"] for s in load_loop(workdir / "loop.json")["steps"]] == [0]  # nothing written


def test_the_marker_calibration_is_part_of_a_step_s_state_and_old_records_read_as_scalar(workdir: Path) -> None:
    """A repeat trained with the per-pad matrices is another state than a step recorded with the scalar; a record
    written before the key existed (every such run saw the scalar) is the scalar's state."""
    runner = CliRunner()
    _artifacts(workdir, sim_only_tp=2.0, rmse=3e-4)
    assert runner.invoke(app, ["loop", "record", "0-baseline"]).exit_code == 0
    doc = load_loop(workdir / "loop.json")
    assert doc["steps"][0]["model"]["tactile_calibration"] == "scalar"
    del doc["steps"][0]["model"]["tactile_calibration"]  # as a loop file of before the key
    (workdir / "loop.json").write_text(json.dumps(doc))
    write_params(workdir / "params.yaml", {"train": {"seed": 1}})
    assert runner.invoke(app, ["loop", "record", "0-baseline"]).exit_code == 0  # the same state: a seed repeat
    write_params(workdir / "params.yaml", {"train": {"seed": 2, "tactile_calibration": "matrix"}})
    res = runner.invoke(app, ["loop", "record", "0-baseline"])
    assert res.exit_code == 2 and "'tactile_calibration': 'matrix'" in res.output
    assert [s["model"]["train_seed"] for s in load_loop(workdir / "loop.json")["steps"]] == [0, 1]
