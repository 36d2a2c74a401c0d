"""calibrate and label-real on the tiny world: the planted gain comes back, labels obey the physics."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from learning.metrics import f1_pooled
from physics.labels import place_points_per_frame
from physics.rotations import quat_to_matrix
from pipeline.store import open_artifact
from schemas.measurement import MEASURED
from schemas.oracle import ORACLE
from schemas.real import REAL_LABELS, STATUS_NAMES
from stages.worlds import load_world
from tests.conftest import REPO


@pytest.fixture(scope="session")
def tiny_real(tiny_pipeline: Path) -> Path:
    """artifacts/real of the tiny world after measure, calibrate and label-real."""
    return tiny_pipeline / "artifacts" / "real"


def test_calibration_recovers_the_planted_gain(tiny_real: Path) -> None:
    cal = json.loads((tiny_real / "calibration.json").read_text())
    planted = load_world("tiny", REPO).gain_error
    assert cal["gain"] == pytest.approx(planted, rel=0.03)
    assert cal["fit"]["r2"] > 0.99
    assert cal["scf"]["stage"] == "calibrate" and "calibration_recording" in cal["scf"]["inputs"]
    # the tiny world's sensor is viscoelastic: unloading reads differently from loading
    assert cal["loading_unloading_gap"]["mean_abs_relative"] > 0.01


def test_real_labels_keep_the_solved_force_within_the_gap_and_the_gate(tiny_real: Path) -> None:
    labels = open_artifact(tiny_real / "labels.zarr", REAL_LABELS)
    m = open_artifact(tiny_real / "measured.zarr", MEASURED)
    force = labels.numpy("force").astype(float)
    off = labels.numpy("in_contact") == 0
    assert np.all(force[off] == 0) and np.all(labels.numpy("prob")[off] == 0)
    status = labels.numpy("status")
    assert np.all(status[off] == STATUS_NAMES.index("no_contact"))
    solved = status == STATUS_NAMES.index("optimal")
    assert solved.sum() > 20
    # the SOCP's forces explain the measured wrench (f = 0 would leave a relative residual of 1) ...
    w_tac = labels.numpy("wrench_tac")
    relative = labels.numpy("wrench_residual")[solved] / np.linalg.norm(w_tac[solved], axis=1)
    assert np.median(relative) < 0.05
    # ... and the labels, the solved forces' normal part spread as the sim labels are, keep the measured force's
    # normal part (the measured wrench is in the gripper's frame: its force turned into the world), no friction
    net = force[solved].sum(axis=1)
    rot = quat_to_matrix(m.numpy("hand_pose")[solved][:, 3:])
    measured_normal = np.einsum("fij,fj->fi", rot, w_tac[solved, :3])[:, 2]
    assert np.all(net[:, :2] == 0) and np.median(net[:, 2]) > 0  # the table pushes the tool up
    assert np.median(np.abs(net[:, 2] - measured_normal) / net[:, 2]) < 0.1
    # only points within the gap of the measured table carry force (label_force.d_thresh: 5 mm)
    pts = place_points_per_frame(m.numpy("tool_points").astype(float), m.numpy("tool"), m.numpy("tool_pose"))
    height = pts[..., 2] - m.numpy("table_z")[:, None]
    assert np.all(force[height > 0.005 + 1e-9] == 0)
    assert np.any(np.linalg.norm(force, axis=-1) > 0)


def test_pseudo_labels_agree_with_the_oracle(tiny_real: Path) -> None:
    labels = open_artifact(tiny_real / "labels.zarr", REAL_LABELS)
    oracle = open_artifact(tiny_real / "oracle.zarr", ORACLE)
    assert f1_pooled(labels.numpy("prob"), oracle.numpy("prob")) > 0.6


def test_label_real_needs_calibration(workdir: Path, tiny_real: Path) -> None:
    shutil.copytree(tiny_real, workdir / "artifacts" / "real", ignore=shutil.ignore_patterns("calibration.json"))
    from typer.testing import CliRunner

    from commands.cli import app

    res = CliRunner().invoke(app, ["run", "stage", "label-real"])
    assert res.exit_code == 2 and "artifacts/real/calibration.json: input of stage label-real is missing" in res.output


def test_world_labels_scores_the_tiny_world_s_pseudo_labels(tiny_real: Path) -> None:
    from typer.testing import CliRunner

    from commands.cli import app

    res = CliRunner().invoke(app, ["world", "labels", "--real", str(tiny_real)])
    assert res.exit_code == 0, res.output
    assert "scraper" in res.output and "crayon" in res.output


def test_solved_frames_left_without_force_are_counted() -> None:
    from stages.label_real import solved_without_force

    force = np.zeros((4, 3, 3))
    force[0, 1] = [0.0, 0.0, 1.0]  # solved, with force
    status = np.array([STATUS_NAMES.index(s) for s in ("optimal", "optimal", "no_contact", "optimal_inaccurate")])
    assert solved_without_force(force, status) == 2  # frames 1 and 3; frame 2 was never in contact


def test_the_wrench_gate_calls_contact_where_the_calibrated_net_force_leaves_the_noise(
    workdir: Path, tiny_real: Path
) -> None:
    """`label_real.gate: wrench`: a frame is in contact where the stored calibrated wrench's net force, against the
    episode's first frame, exceeds mean + k sd of its frames 1..N (physics.pseudo_labels.wrench_signal); the labels
    say which gate made them."""
    from physics.pseudo_labels import noise_thresholds, wrench_signal
    from pipeline.context import run_stage
    from tests.conftest import write_params

    shutil.copytree(tiny_real, workdir / "artifacts" / "real", ignore=shutil.ignore_patterns("labels.zarr"))
    write_params(workdir / "params.yaml", {"label_real": {"gate": "wrench", "noise_k": 5.0}})
    run_stage("label-real")
    labels = open_artifact(workdir / "artifacts/real/labels.zarr", REAL_LABELS)
    episode = open_artifact(tiny_real / "measured.zarr", MEASURED).numpy("episode")
    signal = wrench_signal(labels.numpy("wrench_tac"))
    ids, thr = noise_thresholds(signal, episode, 10, 5.0)
    expected = signal > thr[np.searchsorted(ids, episode)]
    assert labels.attrs["gate"] == "wrench"
    np.testing.assert_array_equal(labels.numpy("in_contact") == 1, expected)
    by_markers = open_artifact(tiny_real / "labels.zarr", REAL_LABELS)
    assert by_markers.attrs["gate"] == "markers" and 0 < expected.sum() < len(expected)
