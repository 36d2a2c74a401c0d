"""train@<variant> on the tiny pipeline: outputs, reproducibility, aligned builds on sim-only, safe loading."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from learning.pointnet2 import ContactFieldNet, NetConfig
from learning.train import load_checkpoint
from pipeline.cli import app
from pipeline.context import run_stage

pytestmark = pytest.mark.usefixtures("_one_thread")


@pytest.fixture(scope="module")
def _one_thread():
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(prev)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_sim_only_then_aligned(tiny_pipeline: Path) -> None:
    root = tiny_pipeline
    run_stage("train@sim-only", "params.yaml", root=root)
    model_dir = root / "artifacts/models/sim-only"
    first = _sha(model_dir / "weights.pt")
    # weights load without unpickling code, into the architecture the config names
    state = load_checkpoint(model_dir / "weights.pt")
    ContactFieldNet(NetConfig()).load_state_dict(state)
    config = json.loads((model_dir / "config.json").read_text())
    assert config["variant"]["name"] == "sim-only" and config["parameters"] == 441252
    curves = json.loads((root / "artifacts/plots/train-sim-only.json").read_text())
    assert [c["stage"] for c in curves["curves"]] == ["sim"]

    run_stage("train@sim-only", "params.yaml", root=root)
    assert _sha(model_dir / "weights.pt") == first, "same params and seed must give the same weights"

    run_stage("train@aligned", "params.yaml", root=root)
    curves = json.loads((root / "artifacts/plots/train-aligned.json").read_text())
    assert [c["stage"] for c in curves["curves"]] == ["real"]
    assert curves["scf"]["inputs"]["model@sim-only"]["path"] == "artifacts/models/sim-only"
    assert _sha(root / "artifacts/models/aligned/weights.pt") != first


def test_unknown_variant_and_missing_cuda(tiny_pipeline: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tiny_pipeline)
    res = CliRunner().invoke(app, ["run", "stage", "train@bogus"])
    assert res.exit_code == 2 and "unknown variant 'bogus' of train; known: aligned, sim-only" in res.output
    if not torch.cuda.is_available():
        res = CliRunner().invoke(app, ["run", "stage", "train@real-only", "--device", "cuda"])
        assert res.exit_code == 2 and "no CUDA device" in res.output
