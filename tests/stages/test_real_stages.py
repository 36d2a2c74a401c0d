"""calibrate and label-real on the tiny world: the planted gain comes back, labels obey the physics."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from learning.metrics import f1_pooled
from physics.labels import quat_to_matrix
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


def test_real_labels_obey_the_cone_and_the_gate(tiny_real: Path) -> None:
    labels = open_artifact(tiny_real / "labels.zarr", REAL_LABELS)
    m = open_artifact(tiny_real / "measured.zarr", MEASURED)
    force = labels.numpy("force").astype(float)
    rot = quat_to_matrix(m.numpy("tool_pose")[:, 3:])
    inward = -np.einsum("fij,fpj->fpi", rot, m.numpy("tool_normals")[m.numpy("tool")].astype(float))
    mag = np.linalg.norm(force, axis=-1)
    along = np.einsum("fpk,fpk->fp", force, inward)
    assert np.all(mag <= 2 * along + 1e-5)
    off = labels.numpy("in_contact") == 0
    assert np.all(force[off] == 0) and np.all(labels.numpy("prob")[off] == 0)
    status = labels.numpy("status")
    assert np.all(status[off] == STATUS_NAMES.index("no_contact"))
    solved = status == STATUS_NAMES.index("optimal")
    assert solved.sum() > 20
    # the forces explain the measured wrench (f = 0 would leave a relative residual of 1)
    relative = labels.numpy("wrench_residual")[solved] / np.linalg.norm(labels.numpy("wrench_tac")[solved], axis=1)
    assert np.median(relative) < 0.05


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
