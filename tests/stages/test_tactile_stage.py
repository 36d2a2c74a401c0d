"""tactile on a hand-made dynamics artifact: the inverse model closes, effects apply, bad effects exit 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from commands.cli import app
from pipeline.context import run_stage
from pipeline.store import open_artifact
from schemas.tactile import TACTILE
from tests.conftest import write_params
from tests.fixtures import PAD, write_dynamics

FILTERS_OFF = {"spatial_sigma": 0, "savgol_window": 0, "phase_smoothing": False}


@pytest.fixture
def dynamics(workdir: Path) -> np.ndarray:
    t = np.linspace(0, 1, 20)
    delta = np.zeros((20, 6))
    delta[:, 0] = 0.001 * t  # drag along G x
    delta[:, 2] = -0.0005 * t  # press along the tool axis
    delta[:, 4] = 0.01 * t  # twist about the pad normal
    write_dynamics(workdir / "artifacts/sim/dynamics.zarr", [np.full(20, 0.01)], [0], delta=[delta])
    return delta


def _markers(workdir: Path) -> tuple[np.ndarray, np.ndarray]:
    art = open_artifact(workdir / "artifacts/sim/tactile.zarr", TACTILE)
    return art.numpy("markers").astype(float), art.numpy("wrench_tac")


def test_with_filters_and_effects_off_the_rig_wrench_is_the_grasp_wrench(workdir: Path, dynamics: np.ndarray) -> None:
    write_params(workdir / "params.yaml", {"sensor": {"filters": FILTERS_OFF}})
    run_stage("tactile")
    markers, wrench_tac = _markers(workdir)
    expected = dynamics @ PAD.stiffness().T
    np.testing.assert_allclose(wrench_tac, expected, rtol=1e-5, atol=1e-6 * np.abs(expected).max())
    pressure, traction = PAD.marker_loads(dynamics)
    np.testing.assert_allclose(markers[..., :2], traction / PAD.k_t, rtol=1e-6, atol=1e-12)


def test_an_effect_in_params_changes_only_the_marker_field(workdir: Path, dynamics: np.ndarray) -> None:
    write_params(workdir / "params.yaml", {"sensor": {"filters": FILTERS_OFF}})
    run_stage("tactile")
    base, _ = _markers(workdir)
    write_params(
        workdir / "params.yaml",
        {"sensor": {"filters": FILTERS_OFF, "effects": [{"name": "gain", "params": {"s_x": 2.0}}]}},
    )
    run_stage("tactile")
    gained, _ = _markers(workdir)
    np.testing.assert_allclose(gained[..., 0], 2 * base[..., 0], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(gained[..., 1:], base[..., 1:], rtol=1e-6, atol=1e-12)
    assert open_artifact(workdir / "artifacts/sim/tactile.zarr", TACTILE).attrs["effects"] == [
        {"name": "gain", "params": {"s_x": 2.0}}
    ]


def test_bad_effect_params_exit_2_and_write_nothing(workdir: Path, dynamics: np.ndarray) -> None:
    write_params(workdir / "params.yaml", {"sensor": {"effects": [{"name": "viscoelastic", "params": {"tau_r": 50}}]}})
    res = CliRunner().invoke(app, ["run", "stage", "tactile"])
    assert res.exit_code == 2
    assert "sensor.effects[0] (viscoelastic).params.tau_r: expected 0.001 ≤ value ≤ 10" in res.output
    assert "found 50" in res.output
    assert not (workdir / "artifacts/sim/tactile.zarr").exists()
    write_params(workdir / "params.yaml", {"sensor": {"effects": [{"name": "viscous"}]}})
    res = CliRunner().invoke(app, ["run", "stage", "tactile"])
    assert res.exit_code == 2 and "viscoelastic" in res.output  # lists the known names
