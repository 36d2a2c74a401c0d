"""`scf loop run` at tiny size in a scratch git + DVC repo: the real stages, step 0 and one step of what
diagnose finds, recorded in loop.json, with the table, the run's log and the figure."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from report.loop import load_loop
from tests.integration.test_dvc_repro import SCF, _sh, scratch_repo  # noqa: F401 - the fixture, by its name


@pytest.mark.slow  # the whole tiny DAG twice, policy trainings included: 6.5 min on 2 quiet cores, ~15 loaded
@pytest.mark.timeout(1800)
def test_the_loop_runs_step_0_and_one_step_at_tiny_size(scratch_repo: Path) -> None:  # noqa: F811
    out = _sh([*SCF, "loop", "run", "--max-steps", "1"], scratch_repo)
    steps = load_loop(scratch_repo / "loop.json")["steps"]
    log = json.loads((scratch_repo / "artifacts/loop-run.json").read_text())
    assert steps[0]["name"] == "0-start" and log["steps"][0]["name"] == "0-start"
    # one step more when diagnose found something (or a near-miss to try), else it stopped at step 0
    assert log["stopped"] == ("step limit" if len(log["steps"]) == 2 else "nothing new"), out
    assert len({s["name"] for s in steps}) == sum(s["kept"] for s in log["steps"])
    assert "this run: stopped" in out and (scratch_repo / "artifacts/loop-run.html").is_file()
    assert "The diagnose loop, step by step" in (scratch_repo / "artifacts/report/index.html").read_text()
