"""Per-pad calibration matrices from a multi-axis session (calibration format 2): a planted matrix is recovered,
a session that loads one axis is refused, a format-1 session keeps the scalar, and the calibrated wrench is the
true one."""

from __future__ import annotations

import numpy as np
import pytest

from physics.calibration import (
    CalibrationError,
    calibrated_wrench,
    fit_calibration,
    known_pad_forces,
    pad_forces,
)
from physics.pads import PadModel
from physics.sensor import tactile_wrench
from physics.world import Protocol
from schemas.measurement import MeasurementError, check_calibration

K_T, K_N, HALF_GAP = 11.5, 46.0, 0.01
NOMINAL = PadModel.nominal(K_T, K_N, HALF_GAP)
#: a planted rig: pad 0 a rotated, anisotropic camera gain, pad 1 a weaker camera with a normal-shear cross-talk
PLANTED = np.array(
    [
        [[1.10, 0.08, 0.0], [-0.06, 0.92, 0.0], [0.0, 0.0, 1.45]],
        [[0.70, 0.0, 0.02], [0.0, 0.75, 0.0], [0.05, 0.0, 1.05]],
    ]
)
THREE_AXES = ((0.0, 0.0, -1.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0))


def _session(orientations: tuple[tuple[float, float, float], ...], planted: np.ndarray, version: int = 2):
    """A noiseless session whose rig reads each pad's true per-marker loads through planted⁻¹ (the calibration
    must undo it): the true loads from the quasi-static deflection of the nominal pads."""
    protocol = Protocol(0.1, (0.05, 0.1, 0.2), 6, 2, 30.0, orientations)
    load, loading, legs = protocol.session()
    down = np.asarray(orientations)[legs]
    applied = np.zeros((len(load), 6))
    applied[:, :3] = 9.81 * load[:, None] * down
    total = applied.copy()
    total[:, :3] += 9.81 * 0.1 * down
    delta = np.linalg.solve(NOMINAL.stiffness(), total.T).T
    pressure, traction = PadModel(K_T, K_N, 0.0, 2.0, HALF_GAP).marker_loads(delta)
    true = np.concatenate([traction, pressure[..., None]], axis=-1)
    read = np.einsum("sij,fsmj->fsmi", np.linalg.inv(planted), true)
    markers = NOMINAL.markers_from_loads(read[..., 2], read[..., :2])
    arrays = {
        "t": np.arange(len(load)) / 30.0,
        "markers": markers,
        "applied_wrench": applied,
        "load_mass": load,
        "loading": loading,
        "pose_index": legs,
    }
    attrs = {"format_version": version, "sensor_model": {"k_t": K_T, "k_n": K_N}, "block": {"grasp_half_gap": HALF_GAP}}
    return arrays, attrs, total


def test_a_planted_matrix_is_recovered_from_three_orientations() -> None:
    arrays, attrs, _ = _session(THREE_AXES, PLANTED)
    cal = fit_calibration(arrays, attrs, settle_fraction=0.0, force_only=True)
    assert cal["model"] == "matrix"
    np.testing.assert_allclose(cal["pad_matrices"], PLANTED, atol=1e-6)
    for fit in cal["matrix_fit"]:
        assert fit["r2"] > 1 - 1e-9 and fit["rmse"] < 1e-9
        assert fit["condition"] < 10  # three legs load each pad along all three of its axes


def test_the_calibrated_wrench_is_the_true_one() -> None:
    arrays, attrs, total = _session(THREE_AXES, PLANTED)
    cal = fit_calibration(arrays, attrs, settle_fraction=0.0, force_only=True)
    mats = np.asarray(cal["pad_matrices"])
    grip = NOMINAL.markers_from_loads(*_preload_only())  # the grip's own share, zeroed as every episode is
    got = calibrated_wrench(arrays["markers"], NOMINAL, mats, cal["scale"]) - calibrated_wrench(grip, NOMINAL, mats, 1)
    np.testing.assert_allclose(got, total, atol=1e-6)
    # the scalar cannot: per-pad and per-axis gains are not one number
    scalar = cal["scale"] * (tactile_wrench(arrays["markers"], NOMINAL) - tactile_wrench(grip, NOMINAL))
    assert np.abs(scalar[:, :3] - total[:, :3]).max() > 0.05 * np.abs(total[:, :3]).max()


def _preload_only() -> tuple[np.ndarray, np.ndarray]:
    """The per-marker loads of the preload alone (no deflection), as the session's rig reads them."""
    pressure, traction = PadModel(K_T, K_N, 0.0, 2.0, HALF_GAP).marker_loads(np.zeros(6))
    true = np.concatenate([traction, pressure[..., None]], axis=-1)
    read = np.einsum("sij,smj->smi", np.linalg.inv(PLANTED), true)
    return read[..., 2], read[..., :2]


def test_identity_matrices_give_the_nominal_wrench() -> None:
    rng = np.random.default_rng(0)
    markers = rng.normal(0.0, 1e-4, (5, 2, 63, 3))
    eye = np.broadcast_to(np.eye(3), (2, 3, 3))
    np.testing.assert_allclose(calibrated_wrench(markers, NOMINAL, eye, 1.0), tactile_wrench(markers, NOMINAL))
    np.testing.assert_allclose(calibrated_wrench(markers, NOMINAL, None, 2.0), 2.0 * tactile_wrench(markers, NOMINAL))


def test_a_session_along_one_axis_is_refused_a_matrix() -> None:
    arrays, attrs, _ = _session(((0.0, 0.0, -1.0),), PLANTED)
    with pytest.raises(CalibrationError, match=r"pad_matrices\[0\]\.condition: expected ≤ 100"):
        fit_calibration(arrays, attrs, settle_fraction=0.0, force_only=True)


def test_a_format_1_session_keeps_the_scalar() -> None:
    arrays, attrs, _ = _session(((0.0, 0.0, -1.0),), np.broadcast_to(1.2 * np.eye(3), (2, 3, 3)), version=1)
    del arrays["pose_index"]
    cal = fit_calibration(arrays, attrs, settle_fraction=0.0, force_only=True)
    assert cal["model"] == "scalar" and "pad_matrices" not in cal
    assert cal["scale"] == pytest.approx(1.2, rel=1e-6)


def test_known_pad_forces_split_a_central_force_evenly() -> None:
    w = np.array([[0.0, 0.0, -2.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    f = known_pad_forces(w, NOMINAL)  # (2 frames, 2 pads, 3): e1, e2, n of each pad
    # pad axes: pad 0 e1 = +x, pad 1 e1 = −x; e2 = +z for both; the grasp wrench is the load on the gripper
    np.testing.assert_allclose(f[0, :, 1], [-1.0, -1.0], atol=1e-9)
    np.testing.assert_allclose(f[1, :, 0], [0.5, -0.5], atol=1e-9)
    # the pads' loads integrate back to the wrench (traction along e1, e2; pressure against n)
    pressure, traction = NOMINAL.marker_loads(np.linalg.solve(NOMINAL.stiffness(), w.T).T)
    np.testing.assert_allclose(pad_forces(pressure, traction), f)
    np.testing.assert_allclose(NOMINAL.wrench_from_loads(pressure, traction), w, atol=1e-9)


def test_format_2_needs_the_leg_of_every_frame_and_each_leg_its_reference() -> None:
    arrays, _, _ = _session(THREE_AXES, PLANTED)
    check_calibration(arrays.__getitem__, 2)
    missing = {k: v for k, v in arrays.items() if k != "pose_index"}
    with pytest.raises(MeasurementError, match="calibration.pose_index: expected in format 2"):
        check_calibration(missing.__getitem__, 2)
    no_ref = dict(
        arrays, load_mass=np.where(arrays["pose_index"] == 1, arrays["load_mass"] + 0.01, arrays["load_mass"])
    )
    with pytest.raises(MeasurementError, match=r"unloaded frames \(0 kg, the reference\) in leg 1"):
        check_calibration(no_ref.__getitem__, 2)
    flipped = dict(arrays, applied_wrench=-2 * arrays["applied_wrench"])
    with pytest.raises(MeasurementError, match=r"\|F\| ≈ g·load_mass in leg 0"):
        check_calibration(flipped.__getitem__, 2)


def test_label_real_reads_the_matrices_and_warns_on_a_scalar(capsys: pytest.CaptureFixture[str]) -> None:
    from pipeline.errors import UserError
    from stages.label_real import pad_matrices_of

    np.testing.assert_array_equal(pad_matrices_of({"model": "matrix", "pad_matrices": PLANTED.tolist()}), PLANTED)
    assert capsys.readouterr().err == ""
    assert pad_matrices_of({"scale": 1.1}) is None  # a calibration.json of before format 2
    assert "warning: label-real: the calibration is one scalar" in capsys.readouterr().err
    with pytest.raises(UserError, match=r"pad_matrices: expected two finite 3x3 matrices .* found shape \(2, 3\)"):
        pad_matrices_of({"model": "matrix", "pad_matrices": [[1, 0, 0], [0, 1, 0]]})


def test_the_models_markers_through_the_matrices_are_the_nominal_sensors() -> None:
    """`train.tactile_calibration: matrix`: the rig's markers, through each pad's fitted matrix, are what the nominal
    sensor shows of the true loads (the simulator's view); the scalar leaves the per-pad gains in."""
    from physics.calibration import MarkerCalibration

    arrays, attrs, total = _session(THREE_AXES, PLANTED)
    cal = fit_calibration(arrays, attrs, settle_fraction=0.0, force_only=True)
    assert cal["sensor_model"] == {"k_t": K_T, "k_n": K_N}  # what the matrices are relative to, in the file itself
    delta = np.linalg.solve(NOMINAL.stiffness(), total.T).T
    pressure, traction = PadModel(K_T, K_N, 0.0, 2.0, HALF_GAP).marker_loads(delta)
    nominal = NOMINAL.markers_from_loads(pressure, traction)
    matrix = MarkerCalibration.of(cal, "matrix")
    np.testing.assert_allclose(matrix(arrays["markers"]), nominal, rtol=1e-9, atol=1e-15)
    scalar = MarkerCalibration.of(cal, "scalar")
    np.testing.assert_array_equal(scalar(arrays["markers"]), arrays["markers"] * cal["scale"])
    err = np.abs(scalar(arrays["markers"]) - nominal).max()
    assert err > 0.1 * np.abs(nominal).max()  # one number cannot undo a weak camera and a turned shear axis


def test_a_matrix_calibration_without_its_nominal_model_is_refused() -> None:
    from physics.calibration import MarkerCalibration

    cal = {"model": "matrix", "scale": 1.0, "pad_matrices": PLANTED.tolist()}
    with pytest.raises(CalibrationError, match=r"sensor_model: expected the nominal model's k_t and k_n"):
        MarkerCalibration.of(cal, "matrix")
    with pytest.raises(CalibrationError, match=r"sensor_model: expected the nominal model's k_t and k_n"):
        MarkerCalibration.of(dict(cal, sensor_model={"k_t": 0.0, "k_n": K_N}), "matrix")  # no stiffness to divide by
    assert MarkerCalibration.of(cal, "scalar").how == "scalar"  # the scalar needs no model
    # a format-1 session has only the scalar, whatever was asked
    fallback = MarkerCalibration.of({"model": "scalar", "scale": 1.2}, "matrix")
    assert fallback.how == "scalar" and fallback.scale == 1.2
    bad = dict(cal, sensor_model={"k_t": K_T, "k_n": K_N}, pad_matrices=[[1, 0, 0]])
    with pytest.raises(CalibrationError, match=r"pad_matrices: expected two finite 3x3 matrices"):
        MarkerCalibration.of(bad, "matrix")


def test_a_model_fed_markers_calibrated_otherwise_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    """The stages read train.tactile_calibration, the model its config.json: a mismatch (a param edited after
    training, `scf run stage evaluate` alone) is one error, and a scalar session asked for matrices warns."""
    from learning.model_dir import Cloud, ModelConfig
    from learning.pointnet2 import NetConfig
    from learning.variants import VARIANTS
    from physics.calibration import MarkerCalibration
    from pipeline.errors import UserError
    from schemas.params import TrainParams
    from stages.datasets import check_model_calibration, marker_calibration

    cal = {"model": "matrix", "scale": 1.0, "pad_matrices": PLANTED.tolist(), "sensor_model": {"k_t": K_T, "k_n": K_N}}
    matrix = marker_calibration(cal, TrainParams(tactile_calibration="matrix"))
    config = ModelConfig(VARIANTS["aligned"], NetConfig(), 0.5, {}, cloud=Cloud(512, 0.1, None, "scalar"))
    check_model_calibration(config, MarkerCalibration(1.0), "evaluate: models/aligned")  # as trained
    with pytest.raises(UserError, match=r"evaluate: models/aligned: cloud.tactile_calibration: expected 'matrix'"):
        check_model_calibration(config, matrix, "evaluate: models/aligned")
    assert capsys.readouterr().err == ""
    scalar = marker_calibration({"model": "scalar", "scale": 1.1}, TrainParams(tactile_calibration="matrix"))
    assert scalar.how == "scalar"
    assert "warning: train.tactile_calibration: matrix asked" in capsys.readouterr().err
