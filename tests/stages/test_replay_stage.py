"""replay on the tiny world: aligned to the measured frames, reproduces the measured field up to what the
model lacks (the tiny world's hidden viscoelastic gel and coupling)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.context import run_stage
from pipeline.store import open_artifact
from schemas.measurement import MEASURED
from schemas.replay import REPLAY


def _from_first_frame(x: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    return np.concatenate([x[a:b] - x[a] for a, b in zip(offsets[:-1], offsets[1:], strict=True)])


def test_replay_follows_the_measured_field(tiny_pipeline: Path) -> None:
    run_stage("replay", "params.yaml", root=tiny_pipeline)
    real = tiny_pipeline / "artifacts/real"
    rep, m = open_artifact(real / "replay.zarr", REPLAY), open_artifact(real / "measured.zarr", MEASURED)
    assert rep.numpy("markers").shape == m.numpy("markers").shape
    off = m.numpy("frame_offsets")
    scale = json.loads((real / "calibration.json").read_text())["scale"]
    replayed = _from_first_frame(rep.numpy("markers").astype(float), off)
    measured = _from_first_frame(m.numpy("markers").astype(float), off) * scale
    assert np.corrcoef(replayed.ravel(), measured.ravel())[0, 1] > 0.8
    residual = np.sqrt(np.mean((replayed - measured) ** 2))
    assert residual > 2e-5  # above the tracking noise: the hidden effects are not in the model
    phase = rep.numpy("phase")
    assert set(np.unique(phase)) <= {0, 1, 2} and (phase == 1).any()
