"""The policy stages on the tiny config: demos (the expert through the tiny world's rig), train-policy (a variant
asked for is trained, one not asked for says so), rollout (paired trials, Table III per policy, the same bytes
twice)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from learning.policy.frames import frame_arrays
from pipeline.context import run_stage
from pipeline.store import open_artifact
from schemas.params.policy import DiffusionParams
from schemas.policy import DEMOS, TASK_DEMOS
from tests.conftest import write_params

# the range's upper tables: the fixed start is 1-3.5 cm above them, so 34 steps finish the stroke
FAST = {
    "policy": {
        "tasks": ["scrape", "draw", "peel"],
        "variants": ["vision-only"],
        "scrape": {"steps": 34},
        "draw": {"episodes": 2},
        "peel": {"episodes": 2},
        "demos": {"seen_tools": 1, "episodes": 2, "table_heights": [0.075, 0.1]},
        "diffusion": {"steps": 4, "batch": 8, "warmup_steps": 1},
        "network": {"encoder_dims": [16], "feature_dim": 16, "down_dims": [16, 32], "step_embed": 16},
        "rollout": {"unseen_tools": 0, "seen_trials": 1, "unseen_trials": 0, "table_heights": [0.0875]},
    }
}


@pytest.fixture(scope="module")
def policy_root(semantic_inputs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("policy") / "root"
    shutil.copytree(semantic_inputs / "artifacts", root / "artifacts", ignore=shutil.ignore_patterns(".locks"))
    write_params(root / "params.yaml", FAST)
    for stage in ("calibrate", "demos", "train-policy@vision-only", "train-policy@scfields", "rollout"):
        run_stage(stage, "params.yaml", root=root)
    return root


def test_demos_record_the_rig_stream_and_the_experts_actions(policy_root: Path) -> None:
    art = open_artifact(policy_root / "artifacts/policy/demos.zarr", DEMOS)
    n = art.numpy
    assert len(n("tool")) == 2 and art.attrs["world"] == "tiny" and art.attrs["task"] == "scrape"
    assert n("frame_stop")[-1] == len(n("t")) and n("step_stop")[-1] == len(n("action"))
    for e in range(2):
        frames = n("step_frame")[n("step_start")[e] : n("step_stop")[e]]
        assert np.all((frames >= n("frame_start")[e]) & (frames < n("frame_stop")[e]))
        assert np.all(np.diff(frames) == 3)  # 30 Hz frames, 10 Hz commands
    assert sorted(np.round(n("table_z"), 6)) == [0.075, 0.1]  # each height of the plan once
    assert np.all(n("success")) and art.attrs["expert_success"] == 1.0
    assert np.abs(n("markers")).max() > 0  # the rig saw the gel deform
    m = json.loads((policy_root / "artifacts/policy/demos.json").read_text())
    assert m["scrape"]["sr"] == 1.0 and m["scrape"]["trials"] == 2 and 0 < m["scrape"]["sr_lo"] < 1.0


def test_train_policy_trains_the_variants_asked_for_and_marks_the_others(policy_root: Path) -> None:
    asked = json.loads((policy_root / "artifacts/policies/vision-only/config.json").read_text())
    assert asked["trained"] and asked["channels"] == ["parts"] and asked["n_action"] == 8
    assert asked["net"]["n_obs"] == 3 and asked["net"]["horizon"] == 16
    assert asked["diffusion"]["lr"] == DiffusionParams().lr and asked["diffusion"]["prediction_type"] == "sample"
    assert set(asked["normalizers"]) == {"points", "low_dim", "actions"}
    # policy.tasks lists draw: a drawing policy beside it, the same network and schedule on drawing's demos
    drawing = json.loads((policy_root / "artifacts/policies/vision-only/draw/config.json").read_text())
    assert drawing["task"] == "draw" and drawing["samples"] > asked["samples"]  # 2 × 100 steps against 2 × 34
    assert {k: v for k, v in drawing.items() if k not in ("task", "samples", "final_loss", "normalizers")} == {
        k: v for k, v in asked.items() if k not in ("samples", "final_loss", "normalizers")
    }
    # and a peeling policy, its cloud the carrot's scan in the table patch's place
    peeling = json.loads((policy_root / "artifacts/policies/vision-only/peel/config.json").read_text())
    assert peeling["task"] == "peel" and peeling["net"] == asked["net"]
    assert (policy_root / "artifacts/policies/vision-only/weights.pt").is_file()
    other = json.loads((policy_root / "artifacts/policies/scfields/config.json").read_text())
    assert other["trained"] is False and not (policy_root / "artifacts/policies/scfields/weights.pt").exists()


def test_rollout_scores_every_policy_on_the_same_trials_and_repeats_its_bytes(policy_root: Path) -> None:
    m = json.loads((policy_root / "artifacts/policy/metrics.json").read_text())["scrape"]
    assert set(m) == {"expert", "blind", "vision-only"}
    for splits in m.values():
        s = splits["all"]
        assert s["trials"] == 1 and 0.0 <= s["sr_lo"] <= s["sr"] <= s["sr_hi"] <= 1.0
        assert 0.0 <= s["eff"] <= 1.0 and 0.0 <= s["eff_norm"] <= 1.0
    assert m["expert"]["all"]["sr"] == 1.0
    assert "p_vs_vision-only" in m["blind"]["all"]  # the reference is the first variant without scfields
    trials = json.loads((policy_root / "artifacts/policy/trials.json").read_text())["scrape"]
    assert [r["table_z"] for r in trials["expert"]] == [r["table_z"] for r in trials["vision-only"]]  # paired
    assert all(r["table_z"] == 0.0875 for r in trials["expert"])  # a height the demos lack
    # the report's rollout figure: the working end and the table's force at each step's frame and the last frame
    tr = trials["expert"][0]["trace"]
    assert len(tr["t"]) == len(tr["path"]) == len(tr["force"]) == trials["expert"][0]["steps"] + 1
    assert (
        max(tr["force"]) > 0.05 and tr["path"][0][2] > tr["path"][len(tr["path"]) // 2][2]
    )  # it came down and touched
    # and the figure's clouds: vision-only's at a quarter, a half and three quarters of the 34 steps, every point
    frames = trials["vision-only"][0]["frames"]
    assert [f["step"] for f in frames] == [8, 17, 25] and "frames" not in trials["expert"][0]
    for f in frames:
        got = frame_arrays(f)
        assert sum(got["kind"]) == len(got["xyz"]) and got["kind"][1:] == [36, 126] and got["prob"] is None
        assert got["t"] == tr["t"][f["step"]]  # the step's observed frame, as the trace has it
    before = (policy_root / "artifacts/policy/trials.json").read_bytes()
    run_stage("rollout", "params.yaml", root=policy_root)
    assert (policy_root / "artifacts/policy/trials.json").read_bytes() == before


def test_demos_and_rollout_run_drawing_and_peeling_by_the_expert_blind_and_the_policies(policy_root: Path) -> None:
    art = open_artifact(policy_root / "artifacts/policy/task_demos.zarr", TASK_DEMOS)
    n = art.numpy
    np.testing.assert_array_equal(n("task"), [0, 0, 1, 1])  # draw's two, then peel's
    assert art.attrs["tasks"] == ["draw", "peel"] and art.attrs["expert_success"] == {"draw": 1.0, "peel": 1.0}
    assert np.all(n("consistency")[:2] >= 0.9) and np.all(n("consistency")[2:] == 0.0)
    assert np.all(n("peel_length")[2:] > 0.8 * 0.06) and np.all(n("cut_in")[2:]) and not np.any(n("cut_in")[:2])
    assert n("frame_stop")[-1] == len(n("t")) and n("step_stop")[-1] == len(n("action"))
    m = json.loads((policy_root / "artifacts/policy/demos.json").read_text())
    assert m["draw"]["success"]["rate"] == 1.0 and m["draw"]["snap"]["rate"] == 0.0
    assert m["peel"]["cut_in"]["rate"] == 1.0 and m["peel"]["peel_length"]["lo"] <= m["peel"]["peel_length"]["mean"]
    rolled = json.loads((policy_root / "artifacts/policy/metrics.json").read_text())
    for task, key, policies, ref in (
        ("draw", "consistency", {"expert", "blind", "vision-only"}, "vision-only"),  # a drawing policy, trained
        ("peel", "peel_length", {"expert", "blind", "vision-only"}, "vision-only"),  # a peeling policy too
    ):
        assert set(rolled[task]) == policies
        a = rolled[task]["blind"]["all"]
        assert a["trials"] == 1 and f"p_vs_{ref}" in a and a[key]["lo"] <= a[key]["mean"] <= a[key]["hi"]
    assert rolled["draw"]["expert"]["all"]["success"]["rate"] == 1.0
    # the report's chapter reads what the stages wrote: every task's table, and a figure where two policies ran
    from report.policy import policy_sections

    trials = json.loads((policy_root / "artifacts/policy/trials.json").read_text())
    sections = dict(policy_sections(rolled, trials, m))
    for heading in ("Table III: scraping", "Table IV: crayon drawing", "Table V: peeling"):
        assert "<td>expert</td>" in sections[heading] and "<td>blind</td>" in sections[heading]
    assert (
        "A crayon drawing rollout: expert beside blind" in sections
        and "A peeling rollout: expert beside blind" in sections
    )
    assert "A scraping rollout: expert beside blind" in sections  # vision-only alone: no scfields to set it beside
