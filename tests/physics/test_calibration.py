"""Tactile-wrench scale calibration (docs/design.md 5.7, paper appendix "Real-World Sensor Calibration")."""

from __future__ import annotations

import numpy as np
import pytest

from physics.calibration import CalibrationResult, fit_scale
from physics.pads import PadModel
from physics.sensor import tactile_wrench

G = 9.81
SCALE = 1.7  # W_known = SCALE * W_tac: the sensor under-reads
LOADS = np.array([0.0, 0.05, 0.1, 0.2, 0.5, 1.0])  # kg placed on the block


def recording(rng: np.random.Generator, per_load: int = 40, noise: float = 0.01, offset=None, extra_unloaded: int = 0):
    """Known wrench at the gripper (block weight + load at a lever arm) and the tactile reading of it."""
    masses = np.r_[np.repeat(LOADS, per_load), np.zeros(extra_unloaded)]
    arm = np.array([0.01, 0.0, 0.03])  # where the block's centre sits in G
    block = 0.08
    force = np.zeros((len(masses), 3))
    force[:, 2] = -(block + masses) * G
    w_known = np.c_[force, np.cross(arm, force)]
    offset = np.r_[0.3, -0.2, 0.5, 0.01, 0.0, -0.004] if offset is None else offset  # preload imbalance, bias
    w_tac = w_known / SCALE + offset + rng.normal(scale=noise, size=w_known.shape)
    return w_tac, w_known, masses == 0.0


def test_recovers_known_scale_from_noisy_data() -> None:
    rng = np.random.default_rng(0)
    w_tac, w_known, unloaded = recording(rng)
    res = fit_scale(w_tac, w_known, unloaded)
    assert isinstance(res, CalibrationResult)
    assert res.scale == pytest.approx(SCALE, rel=0.01)
    assert res.r2 > 0.999
    assert res.n_frames == (len(LOADS) - 1) * 40 and res.n_unloaded == 40
    assert res.rmse == pytest.approx(SCALE * 0.01, rel=0.2)  # the residual is the tactile noise, scaled
    full = fit_scale(w_tac, w_known, unloaded, force_only=False)
    assert full.scale == pytest.approx(SCALE, rel=0.01) and full.rows == "wrench"


def test_unloaded_frames_do_not_bias_the_scale() -> None:
    rng = np.random.default_rng(1)
    w_tac, w_known, unloaded = recording(rng, noise=0.05, extra_unloaded=4000)
    many = fit_scale(w_tac, w_known, unloaded)
    few = fit_scale(w_tac[: len(LOADS) * 40], w_known[: len(LOADS) * 40], unloaded[: len(LOADS) * 40])
    assert many.scale == pytest.approx(SCALE, rel=0.01) and few.scale == pytest.approx(SCALE, rel=0.01)
    assert many.scale == pytest.approx(few.scale, rel=0.01)  # the extra frames only sharpen the reference
    # Why the reference matters: a naive fit through the raw wrenches soaks up the offset.
    x, y = w_tac[:, :3], w_known[:, :3]
    naive = np.sum(x * y) / np.sum(x * x)
    assert abs(naive / SCALE - 1.0) > 0.05
    # And fitting the unloaded frames as rows (pure noise in ΔW_tac) would attenuate the scale.
    ref = w_tac[unloaded].mean(0), w_known[unloaded].mean(0)
    dx, dy = (w_tac - ref[0])[:, :3], (w_known - ref[1])[:, :3]
    assert np.sum(dx * dy) / np.sum(dx * dx) < many.scale - 0.01


def test_each_recording_has_its_own_reference() -> None:
    rng = np.random.default_rng(2)
    a = recording(rng, offset=np.r_[0.3, -0.2, 0.5, 0.0, 0.0, 0.0])
    b = recording(rng, offset=np.r_[-1.0, 0.4, 2.0, 0.02, 0.01, 0.0])  # the sensor drifted in between
    w_tac, w_known, unloaded = (np.concatenate([u, v]) for u, v in zip(a, b, strict=True))
    rec = np.repeat([0, 1], len(a[0]))
    assert fit_scale(w_tac, w_known, unloaded, recording=rec).scale == pytest.approx(SCALE, rel=0.01)
    assert abs(fit_scale(w_tac, w_known, unloaded).scale / SCALE - 1.0) > 0.01  # one shared reference is wrong


def test_bad_frames_dropped_and_unfittable_input_raises() -> None:
    rng = np.random.default_rng(3)
    w_tac, w_known, unloaded = recording(rng)
    w_tac[5, 2] = np.nan
    assert fit_scale(w_tac, w_known, unloaded).scale == pytest.approx(SCALE, rel=0.01)
    with pytest.raises(ValueError, match="unloaded"):
        fit_scale(w_tac, w_known, np.zeros_like(unloaded))
    with pytest.raises(ValueError, match="loaded"):
        fit_scale(w_tac, w_known, np.ones_like(unloaded))


def test_marker_gain_is_recovered_through_the_pad_model() -> None:
    """Known weight → in-hand displacement → markers read with a gain error → tactile wrench → scale = 1/gain."""
    pad = PadModel.from_overall(4000.0, 4.0, 2.0, 10.0, 0.008)
    rng = np.random.default_rng(4)
    masses = np.repeat(LOADS, 10)
    force = np.zeros((len(masses), 3))
    force[:, 2] = -(0.08 + masses) * G
    w_known = np.c_[force, np.cross([0.005, 0.0, 0.02], force)]
    delta = np.linalg.solve(pad.stiffness(), w_known.T).T
    gain = 0.8
    markers = gain * pad.markers_from_loads(*pad.marker_loads(delta))
    markers = markers + rng.normal(scale=1e-7, size=markers.shape)
    np.testing.assert_allclose(tactile_wrench(markers / gain, pad)[0], w_known[0], atol=1e-3)
    res = fit_scale(tactile_wrench(markers, pad), w_known, masses == 0.0)
    assert res.scale == pytest.approx(1.0 / gain, rel=0.01) and res.r2 > 0.999


def test_to_dict_is_plain() -> None:
    res = CalibrationResult(scale=np.float64(1.5), r2=0.99, rmse=0.01, n_frames=10)
    d = res.to_dict()
    assert d["scale"] == 1.5 and type(d["scale"]) is float and d["n_frames"] == 10 and d["rows"] == "force"
