"""`scf loop record / show` and the report's loop panel: the steps kept, compared paired, recovery computed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import zarr
from typer.testing import CliRunner

from commands.cli import app
from report.loop import load_loop, markdown, step_table

SPLITS = ["sim", "real_scraper", "real_crayon", "real_peeler"]
VARIANTS = ["aligned", "sim-only", "real-only"]


def _artifacts(root: Path, sim_only_tp: float, rmse: float) -> None:
    """A diagnosis and an evaluation's frames: 4 episodes x 3 frames per real split; aligned at F1 0.8."""
    (root / "artifacts/diagnose").mkdir(parents=True, exist_ok=True)
    (root / "artifacts/diagnose/diagnose.json").write_text(json.dumps({
        "heldout_rmse": {"model": rmse, "noise_floor": 2e-5, "final": rmse}, "accepted": ["gain"],
        "rest": {"remedy": {"train.tactile_reference": "rest"}}}))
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
    assert table[0].startswith("| step | marker RMSE (× floor) | real scrapers: sim-only F1 |")
    assert table[3].startswith("| 1-effects | 100.0 µm (5.0×) | 0.500 [0.500, 0.500] |")
    res = runner.invoke(app, ["loop", "show", "--markdown"])
    assert res.exit_code == 0 and "1-effects" in res.output
    assert runner.invoke(app, ["loop", "record", "1-effects"]).exit_code == 0  # the same name replaces
    assert len(load_loop(workdir / "loop.json")["steps"]) == 2


def test_a_broken_loop_file_is_one_clear_error(workdir: Path) -> None:
    (workdir / "loop.json").write_text('{"step": 1}')
    res = CliRunner().invoke(app, ["loop", "show"])
    assert res.exit_code == 2 and "loop.json: expected a loop file with a `steps` list" in res.output
