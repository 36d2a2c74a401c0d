"""train@<variant> on the tiny pipeline: outputs, reproducibility, aligned builds on sim-only, safe loading."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from commands.cli import app
from learning.pointnet2 import ContactFieldNet, NetConfig
from learning.train import load_checkpoint
from pipeline.context import run_stage
from pipeline.params import params_yaml, read_yaml
from pipeline.registry import VARIANTS


@pytest.fixture(scope="module")
def _one_thread():
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(prev)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def trained(tiny_pipeline: Path, _one_thread: None) -> Path:
    """Every variant trained on the tiny pipeline (sim-only first: aligned builds on it)."""
    for variant in sorted(VARIANTS, key=lambda v: v != "sim-only"):
        run_stage(f"train@{variant}", "params.yaml", root=tiny_pipeline)
    return tiny_pipeline


def test_sim_only_then_aligned(trained: Path, tmp_path: Path) -> None:
    root = trained
    model_dir = root / "artifacts/models/sim-only"
    first = _sha(model_dir / "weights.pt")
    # weights load without unpickling code, into the architecture the config names
    state = load_checkpoint(model_dir / "weights.pt")
    ContactFieldNet(NetConfig()).load_state_dict(state)
    config = json.loads((model_dir / "config.json").read_text())
    assert config["variant"]["name"] == "sim-only" and config["parameters"] == 441252
    curves = json.loads((root / "artifacts/plots/train-sim-only.json").read_text())
    assert [c["stage"] for c in curves["curves"]] == ["sim"]

    # another training seed: the same frames, other weights; then the pipeline's own seed again, bit for bit
    doc = read_yaml(root / "params.yaml")
    seeded = tmp_path / "params-seed-1.yaml"
    seeded.write_text(params_yaml({**doc, "train": {**doc["train"], "seed": 1}}))
    run_stage("train@sim-only", seeded, root=root)
    other = json.loads((model_dir / "config.json").read_text())
    ours, theirs = config["summary"]["sim"], other["summary"]["sim"]
    assert _sha(model_dir / "weights.pt") != first and theirs["best_loss"] != ours["best_loss"]
    assert theirs["train_frames"] == ours["train_frames"] and other["threshold"] is not None
    run_stage("train@sim-only", "params.yaml", root=root)
    assert _sha(model_dir / "weights.pt") == first, "same params and seed must give the same weights"

    curves = json.loads((root / "artifacts/plots/train-aligned.json").read_text())
    assert [c["stage"] for c in curves["curves"]] == ["real"]
    assert curves["scf"]["inputs"]["model@sim-only"]["path"] == "artifacts/models/sim-only"
    assert _sha(root / "artifacts/models/aligned/weights.pt") != first

    # a pre-trained model's real stage rehearses sim frames; the from-scratch baseline sees real data only
    def real_summary(variant: str) -> dict:
        return json.loads((root / f"artifacts/models/{variant}/config.json").read_text())["summary"]["real"]

    aligned, scratch = real_summary("aligned"), real_summary("real-only")
    assert aligned["rehearsal_frames"] > 0 and scratch["rehearsal_frames"] == 0
    assert aligned["train_frames"] == scratch["train_frames"] + aligned["rehearsal_frames"]


def test_unknown_variant_and_missing_cuda(trained: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(trained)
    res = CliRunner().invoke(app, ["run", "stage", "train@bogus"])
    assert res.exit_code == 2 and "unknown variant 'bogus' of train; known: aligned, sim-only" in res.output
    if not torch.cuda.is_available():
        res = CliRunner().invoke(app, ["run", "stage", "train@real-only", "--device", "cuda"])
        assert res.exit_code == 2 and "no CUDA device" in res.output


def test_evaluate_scores_every_variant_on_every_split(trained: Path) -> None:
    run_stage("evaluate", "params.yaml", root=trained)
    metrics = json.loads((trained / "artifacts/eval/metrics.json").read_text())
    for split in ("sim", "real_scraper", "real_crayon"):
        for variant in VARIANTS:
            f1 = metrics[f"{split}.{variant}.f1"]
            assert f1 is None or 0.0 <= f1 <= 1.0
            assert metrics[f"{split}.{variant}.force_mse"] >= 0.0
    assert "real_scraper.aligned.f1_oracle" in metrics and "sim.aligned.f1_oracle" not in metrics
    # the draw does not look at the pseudo-labels: the frames without a valid one are counted, not dropped
    for split in ("real_scraper", "real_crayon"):
        frames, without = metrics[f"{split}.frames"], metrics[f"{split}.frames_without_pseudo_label"]
        assert frames > 0 and 0 <= without <= frames
    assert metrics["sim.frames_without_pseudo_label"] == 0
    # every scored frame falls on one side of the near-surface band, scored against the orderings' truth
    assert metrics["near_surface.band"] == 0.005
    for split, suffix in (("sim", ""), ("real_scraper", "_oracle"), ("real_crayon", "_oracle")):
        near, far = metrics[f"{split}.near_surface.frames"], metrics[f"{split}.far_surface.frames"]
        assert near + far == metrics[f"{split}.frames"]
        for subset, n in (("near_surface", near), ("far_surface", far)):
            assert (f"{split}.{subset}.aligned.f1{suffix}" in metrics) == (n > 0)
            assert (f"{split}.{subset}.no-tactile.f1{suffix}.p" in metrics) == (n > 0)
    assert not any(k.startswith("real_peeler.") for k in metrics)  # qualitative only
    for split in ("sim", "real_scraper", "real_crayon"):
        for suffix in ("", "_oracle") if split != "sim" else ("",):
            assert f"{split}.aligned.f1_cal{suffix}" in metrics
            # no probability head trained: its F1 is n/a, not a score of an untrained head
            for m in ("f1", "f1_frame", "f1_cal"):
                assert metrics[f"{split}.no-prob.{m}{suffix}"] is None
                assert metrics[f"{split}.no-prob.{m}{suffix}.diff"] is None
            # every other variant against aligned: difference, its interval, p (none for aligned itself)
            for variant in VARIANTS:
                for m in ("f1", "f1_cal", "f1_frame", "force_mse", "force_nmse"):
                    keys = [f"{split}.{variant}.{m}{suffix}.{c}" for c in ("diff", "diff_lo", "diff_hi", "p")]
                    if variant == "aligned":
                        assert not any(k in metrics for k in keys)
                        continue
                    diff, lo, hi, p = (metrics[k] for k in keys)
                    if diff is not None and lo is not None:
                        assert lo <= hi and 0.0 <= p <= 1.0
    tables = (trained / "artifacts/eval/tables.md").read_text()
    assert "real_crayon — the class unseen" in tables and "Δ f1 vs aligned [interval], p" in tables
    assert tables.count("; the oracle's table scores all ") == 2  # under each real split's pseudo-GT table
    assert "| no-prob | n/a | n/a | n/a |" in tables  # f1, f1_cal, f1_frame
    assert "### Near-surface frames: where the rig's geometry cannot decide" in tables
    threshold = json.loads((trained / "artifacts/models/aligned/config.json").read_text()).get("threshold")
    if threshold is None:  # a training stage that writes no threshold yet: the fallback, flagged
        assert "aligned 0.500 †" in tables and "| aligned † |" in tables
    else:
        config = json.loads((trained / "artifacts/models/aligned/config.json").read_text())
        chosen = config["summary"]["real"]["chosen_threshold"]  # the one its head holds folded behind a 0.5
        named = (
            f"aligned {threshold:.3f} (folded: {chosen:.3f} chosen),"
            if threshold == 0.5
            else f"aligned {threshold:.3f},"
        )
        assert named in tables and "| aligned |" in tables
    assert "no-prob n/a (no probability head)" in tables
    # every paper ordering is judged on the splits the tiny run has, its verdict matching its flat metrics
    from learning.orderings import ORDERINGS

    assert "### The paper's orderings (paired over episodes)" in tables
    judged = 0
    for o in ORDERINGS:
        rows = [line for line in tables.splitlines() if line.startswith(f"| {o.claim} |")]
        if f"orderings.{o.key}.holds" not in metrics:  # a split the run does not have
            assert not rows
            continue
        holds, judged = metrics[f"orderings.{o.key}.holds"], judged + 1
        assert rows[0].endswith("| n/a |" if holds is None else "| holds |" if holds == 1.0 else "| fails |"), rows
    assert judged >= 6  # the sim orderings at least
    # each stage's force gain is recorded (and folded into the saved head): aligned's own stage is real
    gains = {
        v: json.loads((trained / f"artifacts/models/{v}/config.json").read_text())["force_gain"]
        for v in ("aligned", "sim-only")
    }
    assert set(gains["aligned"]) == {"real"} and set(gains["sim-only"]) == {"sim"}
    assert all(g >= 0.0 for v in gains.values() for g in v.values())


def test_every_model_directory_reads_back_to_its_bytes(trained: Path) -> None:
    """What the train stage wrote is what learning/model_dir.py reads: every key a field, the same bytes again."""
    import dataclasses

    from learning.model_dir import ModelConfig

    for variant in VARIANTS:
        path = trained / f"artifacts/models/{variant}"
        config = ModelConfig.read(path)
        assert config.variant.name == variant
        assert config.text() == (path / "config.json").read_text()
        # every field written (`members` only by an ensemble: a one-network model's bytes stay as they were)
        fields = sorted(f.name for f in dataclasses.fields(ModelConfig) if f.name != "members")
        assert sorted(json.loads(config.text())) == fields


def test_report_of_the_pipeline_renders_offline_without_console_errors(trained: Path, tmp_path: Path) -> None:
    from tests.integration.test_report_browser import _chromium, assert_first_screen, render_first_screen

    if not (trained / "artifacts/eval/metrics.json").exists():
        run_stage("evaluate", "params.yaml", root=trained)
    for stage in ("replay", "diagnose", "semantic", "fields", "crayon-side"):
        run_stage(stage, "params.yaml", root=trained)
    from tests.report.test_policy_section import write_policy_fixture

    write_policy_fixture(trained)  # the policy stages' JSON (tests/stages/test_policy_stages.py runs them)
    run_stage("report", "params.yaml", root=trained)
    page = (trained / "artifacts/report/index.html").read_text()
    assert "<table>" in page and "real_crayon" in page and "Training curves" in page
    assert "The SCField export: a measured episode" in page and 'id="fields-episode"' in page
    assert '<td>no-prob</td><td class="num">n/a</td>' in page  # the untrained head's F1
    assert "Diagnose: model vs measurements" in page and "Held-out RMSE by step" in page
    assert "The semantic field: part IoU and mIoU" in page and "<td>crayon</td><td>tip</td>" in page
    assert "Crayon side: which end to approach" in page and "unseen tips: blunt" in page and "Fisher" in page
    assert "Table III: scraping" in page and 'id="rollout-scrape"' in page and "Table IV: crayon drawing" in page
    # the near-surface summary among the results, before the claims that fail, and again in the full tables
    near = page.index("Near-surface frames: where the rig")
    assert near < page.index("The claims that fail") < page.rindex("Near-surface frames: where the rig")
    # the first screen's frame: aligned and sim-only predicted on the evaluation's real scraper frame, beside the truth
    svg = page[page.index('<svg xmlns="http://www.w3.org/2000/svg"') :]
    svg = svg[: svg.index("</svg>")]
    assert 'id="first-frame-svg"' in svg and all(
        f">{s}</text>" in svg for s in ("aligned", "sim-only", "truth (oracle)")
    )
    assert 'id="diagnose-verdict"' in page and 'id="next-step"' in page
    from report.html import plotly_js

    assert plotly_js()[:200] not in page and page.count('id="plotly-gz"') == 1  # plotly.js once, gzip'd
    assert 'src="http' not in page and 'href="http' not in page
    assert len(page.encode()) < 3_000_000
    layout, dom = render_first_screen(_chromium(), tmp_path, page, name="report", shot=False)  # every <details> open
    assert_first_screen(layout, dom)


def test_an_ensemble_model_trains_evaluates_and_aligns_member_by_member(trained: Path, tmp_path: Path) -> None:
    """train.members 2: each member its own weights, the model dir one ensemble that evaluate runs; aligned
    fine-tunes sim-only's members one by one and refuses a member count other than its prior's."""
    import shutil

    from learning.ensemble import member_states
    from learning.model_dir import ModelConfig, load_weights

    root = tmp_path / "root"
    shutil.copytree(trained, root)
    doc = read_yaml(root / "params.yaml")
    two = tmp_path / "params-members-2.yaml"
    two.write_text(params_yaml({**doc, "train": {**doc["train"], "members": 2}}))
    single = load_weights(root / "artifacts/models/sim-only")
    run_stage("train@sim-only", two, root=root)
    config = ModelConfig.read(root / "artifacts/models/sim-only")
    first, second = member_states(load_weights(root / "artifacts/models/sim-only"), config.members)
    assert config.members == 2 and config.threshold == 0.5
    assert all(torch.equal(first[k], v) for k, v in single.items()), "member 0 is the one-network model"
    assert not all(torch.equal(second[k], v) for k, v in single.items())
    assert {"sim", "sim@1"} <= set(config.summary) and {"sim", "sim@1"} <= set(config.force_gain)
    run_stage("train@aligned", two, root=root)
    aligned = ModelConfig.read(root / "artifacts/models/aligned")
    assert aligned.members == 2 and {"real", "real@1"} <= set(aligned.summary)
    run_stage("evaluate", two, root=root)
    metrics = json.loads((root / "artifacts/eval/metrics.json").read_text())
    assert 0.0 <= metrics["sim.aligned.f1"] <= 1.0 and metrics["sim.sim-only.force_nmse"] > 0.0
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(root)
        res = CliRunner().invoke(app, ["run", "stage", "train@aligned"])
    assert res.exit_code == 2 and "train.members: expected the 2 member(s) of models/sim-only, found 1" in res.output
