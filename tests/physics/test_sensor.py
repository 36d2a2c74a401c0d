"""Sensor response: base model, inverse wrench, post-processing filters, covariates, effect ordering."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from physics.effects import resolve
from physics.pads import COLS, MARKERS, PITCH, ROWS, PadModel, marker_grid
from physics.sensor import (
    FilterConfig,
    apply_filters,
    phase_smoothing,
    respond,
    spatial_filter,
    tactile_wrench,
    temporal_filter,
)
from physics.sensor_state import COVARIATE_NAMES, SensorState, covariates

PAD = PadModel.from_overall(stiffness=1450.0, damping=2.0, normal_ratio=2.0, preload=10.0, half_gap=0.005)


def make_state(
    pressure: np.ndarray,
    traction: np.ndarray | None = None,
    t: np.ndarray | None = None,
    phase: np.ndarray | None = None,
    session_time: np.ndarray | None = None,
    seed: int = 0,
) -> SensorState:
    n = pressure.shape[0]
    t = np.arange(n) / 30.0 if t is None else t
    traction = np.zeros(pressure.shape + (2,)) if traction is None else traction
    return SensorState(
        t=t,
        session_time=t + 100.0 if session_time is None else session_time,
        pressure=pressure,
        traction=traction,
        slip_velocity=np.zeros_like(traction),
        phase=np.ones(n, np.int8) if phase is None else phase,
        pad=PAD,
        rng=np.random.default_rng(seed),
    )


def random_state(n: int = 40, seed: int = 1) -> SensorState:
    rng = np.random.default_rng(seed)
    pressure = PAD.preload / MARKERS + 0.05 * rng.standard_normal((n, 2, MARKERS))
    return make_state(pressure, 0.02 * rng.standard_normal((n, 2, MARKERS, 2)), seed=seed)


# --- base model and inverse -----------------------------------------------------------------------
def test_base_response_is_tau_over_kt_and_p_over_kn() -> None:
    s = random_state()
    m = respond(s, [], FilterConfig.off())
    assert np.array_equal(m[..., :2], s.traction / PAD.k_t)
    assert np.array_equal(m[..., 2], s.pressure / PAD.k_n)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(1e-3, 1e2))
def test_tactile_wrench_inverts_the_base_model(seed: int, scale: float) -> None:
    s = random_state(n=3, seed=seed)
    s = make_state(s.pressure * scale, s.traction * scale)
    w = tactile_wrench(respond(s, [], FilterConfig.off()), PAD)
    ref = PAD.wrench_from_loads(s.pressure, s.traction)
    assert np.linalg.norm(w - ref) <= 1e-9 * np.linalg.norm(ref)


def test_respond_with_grasp_loads_gives_the_grasp_wrench() -> None:
    delta = np.array([[1e-4, -2e-4, 3e-4, 0.01, -0.02, 0.005], [0, 0, 1e-4, 0, 0, 0.01]])
    p, tau = PAD.marker_loads(delta)
    s = make_state(p, tau)
    w = tactile_wrench(respond(s, [], FilterConfig.off()), PAD)
    ref = PAD.stiffness() @ delta.T
    np.testing.assert_allclose(w, ref.T, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


# --- filters -------------------------------------------------------------------------------------
def test_spatial_gaussian_keeps_constants_and_mass_and_only_mixes_the_grid() -> None:
    const = np.full((4, 2, MARKERS, 3), 0.7)
    np.testing.assert_allclose(spatial_filter(const, 0.25), const, rtol=1e-14)
    impulse = np.zeros((4, 2, MARKERS, 3))
    centre = 3 * COLS + 4
    impulse[2, 1, centre, 0] = 1.0
    out = spatial_filter(impulse, 0.25)
    grid = out[2, 1, :, 0].reshape(ROWS, COLS)
    assert grid.sum() == pytest.approx(1.0, rel=1e-12)  # kernel support stays inside the grid
    assert 0 < grid[3, 5] < grid[3, 4] and grid[3, 3] == pytest.approx(grid[3, 5]) == pytest.approx(grid[2, 4])
    other = out.copy()
    other[2, 1, :, 0] = 0.0
    assert not other.any()  # no mixing across frames, pads or channels


def test_savgol_order1_leaves_linear_ramps_and_damps_jitter() -> None:
    t = np.arange(25) / 30.0
    ramp = (0.3 + 2.0 * t)[:, None, None, None] * np.ones((1, 2, MARKERS, 3))
    np.testing.assert_allclose(temporal_filter(ramp, 7, 1), ramp, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(temporal_filter(ramp[:4], 7, 1), ramp[:4], rtol=1e-12)  # window clipped to 3
    assert np.array_equal(temporal_filter(ramp[:1], 7, 1), ramp[:1])
    jitter = ((-1.0) ** np.arange(25))[:, None, None, None] * np.ones((1, 2, MARKERS, 3))
    assert np.abs(temporal_filter(jitter, 7, 1)[3:-3]).max() < 0.2


def test_phase_smoothing_is_an_exact_ramp_from_median_to_boundary() -> None:
    rng = np.random.default_rng(3)
    n = 30
    t = np.cumsum(rng.uniform(0.02, 0.05, n))
    phase = np.array([0] * 8 + [1] * 15 + [2] * 7, np.int8)
    x = rng.standard_normal((n, 2, MARKERS, 3))
    out = phase_smoothing(x, t, phase)
    med = np.median(x[:8], axis=0)
    frac = ((t[:8] - t[0]) / (t[8] - t[0]))[:, None, None, None]
    np.testing.assert_allclose(out[:8], med + frac * (x[8] - med), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(out[0], med)
    med_lift = np.median(x[23:], axis=0)
    frac = ((t[23:] - t[22]) / (t[-1] - t[22]))[:, None, None, None]
    np.testing.assert_allclose(out[23:], x[22] + frac * (med_lift - x[22]), rtol=1e-12, atol=1e-14)
    assert np.array_equal(out[8:23], x[8:23])
    assert np.array_equal(phase_smoothing(x, t, np.zeros(n, np.int8)), x)  # no contact frame: no-op


def test_filter_config_validates_and_stages_switch_off() -> None:
    with pytest.raises(ValueError, match="odd"):
        FilterConfig(savgol_window=6)
    with pytest.raises(ValueError, match="spatial_sigma"):
        FilterConfig(spatial_sigma=-1.0)
    s = random_state()
    base = PAD.markers_from_loads(s.pressure, s.traction)
    assert np.array_equal(apply_filters(base, s, FilterConfig.off()), base)
    assert not np.allclose(apply_filters(base, s, FilterConfig()), base)


# --- covariates ----------------------------------------------------------------------------------
def test_covariates_names_shapes_and_values() -> None:
    n = 40
    t = np.arange(n) / 30.0
    rest = np.full((2, MARKERS), PAD.preload / MARKERS)
    ramp = np.clip(t - 0.3, 0.0, 0.5)  # flat, rising at 1 N/s per marker, then flat
    pressure = rest + ramp[:, None, None] * np.ones((1, 2, MARKERS))
    phase = np.array([0] * 5 + [1] * 30 + [2] * 5, np.int8)
    s = make_state(pressure, t=t, phase=phase)
    cov = covariates(s, mu=0.5)
    assert tuple(cov) == COVARIATE_NAMES
    assert all(v.shape == (n, 2, MARKERS) for v in cov.values())
    np.testing.assert_allclose(cov["load"], ramp[:, None, None] * np.ones((1, 2, MARKERS)), atol=1e-15)
    mid = (t > 0.4) & (t < 0.7)
    np.testing.assert_allclose(cov["load_rate"][mid], 1.0, rtol=1e-9)
    # events: start; phase change at frame 5; the central-difference rate turns positive at frame 9
    # (t = 0.3 s) and back to zero at frame 25 (one frame after the ramp's end at 0.8 s); phase change at 35
    tsc = cov["time_since_change"][:, 0, 0]
    assert tsc[0] == 0 and tsc[4] == pytest.approx(t[4]) and tsc[5] == 0
    assert tsc[20] == pytest.approx(t[20] - t[9]) and tsc[34] == pytest.approx(t[34] - t[25]) and tsc[35] == 0
    assert tsc[39] == pytest.approx(t[39] - t[35])
    np.testing.assert_allclose(cov["shear_ratio"], 0.0)
    np.testing.assert_allclose(cov["session_time"][:, 1, 7], t + 100.0)
    assert cov["marker_row"][0, 0, 3 * COLS + 5] == 3 and cov["marker_col"][0, 0, 3 * COLS + 5] == 5


def test_shear_ratio_and_contact_distance() -> None:
    pressure = np.zeros((1, 2, MARKERS))
    a, b = 2 * COLS + 1, 2 * COLS + 3  # two markers on row 2, two pitches apart
    pressure[0, 0, [a, b]] = [1.0, 3.0]
    pressure[0, 1] = 0.1
    traction = np.zeros((1, 2, MARKERS, 2))
    traction[0, 0, a] = [0.3, 0.4]  # |F_t| = 0.5, F_n = 4
    s = make_state(pressure, traction)
    np.testing.assert_allclose(s.shear_ratio(0.5)[0, :, 0], [0.5 / (0.5 * 4.0), 0.0])
    centre = (1.0 * marker_grid()[a] + 3.0 * marker_grid()[b]) / 4.0
    np.testing.assert_allclose(s.contact_distance[0, 0], np.linalg.norm(marker_grid() - centre, axis=1))
    assert s.contact_distance[0, 0, a] == pytest.approx(1.5 * PITCH)
    np.testing.assert_allclose(s.contact_distance[0, 1], np.linalg.norm(marker_grid(), axis=1), atol=1e-15)


def test_state_rejects_bad_shapes_and_covariates_are_read_only() -> None:
    with pytest.raises(ValueError, match="pressure"):
        make_state(np.zeros((3, 2, 60)))
    s = random_state()
    with pytest.raises(ValueError):
        s.load[0, 0, 0] = 1.0


# --- effect ordering and determinism -------------------------------------------------------------
def test_gel_effects_run_before_the_filters_and_camera_effects_after() -> None:
    s = random_state()
    cfg = FilterConfig()
    [(stiff, sp)] = resolve([{"name": "stiffening", "params": {"u_max": 1e-3}}])
    [(gain, gp)] = resolve([{"name": "gain", "params": {"s_x": 1.3, "theta": 0.2}}])
    base = PAD.markers_from_loads(s.pressure, s.traction)
    expected = gain.apply(apply_filters(stiff.apply(base, s, sp), s, cfg), s, gp)
    # list order puts the camera effect first: levels, not list position, decide the stage
    np.testing.assert_array_equal(respond(s, [(gain, gp), (stiff, sp)], cfg), expected)


def test_noise_is_not_smoothed_by_the_filters() -> None:
    s = make_state(np.full((400, 2, MARKERS), PAD.preload / MARKERS))
    effects = resolve([{"name": "noise", "params": {"sigma": 1e-4, "dropout": 0.0}}])
    clean = respond(s, [], FilterConfig())
    noisy = respond(s, effects, FilterConfig())
    assert np.std(noisy - clean) == pytest.approx(1e-4, rel=0.02)


def test_respond_is_deterministic_for_a_seed() -> None:
    s1, s2, s3 = (random_state(seed=5) for _ in range(3))
    s3 = make_state(s3.pressure, s3.traction, seed=6)
    effects = resolve([{"name": "viscoelastic"}, {"name": "noise", "params": {"sigma": 1e-5, "dropout": 0.1}}])
    a, b, c = (respond(s, effects) for s in (s1, s2, s3))
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()
