"""Effects library: each effect's defining physics, the interface contract, params errors, plugins."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from physics.effects import BUILTIN, EffectError, describe, load_plugins, resolve
from physics.effects.material import first_order_lowpass
from physics.effects.spatial import edge_distance
from physics.pads import COLS, MARKERS, PITCH, PadModel, marker_grid
from physics.sensor import FilterConfig, respond
from physics.sensor_state import SensorState

PAD = PadModel.from_overall(stiffness=1450.0, damping=2.0, normal_ratio=2.0, preload=10.0, half_gap=0.005)
REST_P = PAD.preload / MARKERS
CENTRE = 3 * COLS + 4  # row 3, col 4: the pad centre


def make_state(
    pressure: np.ndarray,
    traction: np.ndarray | None = None,
    t: np.ndarray | None = None,
    session_time: np.ndarray | None = None,
    seed: int = 0,
) -> SensorState:
    n = pressure.shape[0]
    t = np.arange(n) / 30.0 if t is None else t
    traction = np.zeros(pressure.shape + (2,)) if traction is None else traction
    return SensorState(
        t=t,
        session_time=t if session_time is None else session_time,
        pressure=pressure,
        traction=traction,
        slip_velocity=np.zeros_like(traction),
        phase=np.ones(n, np.int8),
        pad=PAD,
        rng=np.random.default_rng(seed),
    )


def one(name: str, **params: float):
    [(effect, p)] = resolve([{"name": name, "params": params}])
    return effect, p


def run(name: str, field: np.ndarray, state: SensorState, **params: float) -> np.ndarray:
    effect, p = one(name, **params)
    return effect.apply(field, state, p)


def random_state(n: int = 30, seed: int = 2) -> tuple[np.ndarray, SensorState]:
    rng = np.random.default_rng(seed)
    s = make_state(REST_P + 0.05 * rng.random((n, 2, MARKERS)), 0.02 * rng.standard_normal((n, 2, MARKERS, 2)))
    return PAD.markers_from_loads(s.pressure, s.traction), s


# --- interface contract --------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(BUILTIN))
def test_every_effect_is_pure_shaped_and_finite_at_defaults(name: str) -> None:
    field, s = random_state()
    before, p_before = field.copy(), s.pressure.copy()
    effect, params = one(name)
    out = effect.apply(field, s, params)
    assert out.shape == field.shape and np.isfinite(out).all()
    assert np.array_equal(field, before) and np.array_equal(s.pressure, p_before)
    with pytest.raises(ValidationError):
        params.__setattr__(next(iter(type(params).model_fields)), 0.0)  # frozen


def test_builtin_names_and_describe() -> None:
    assert list(BUILTIN) == [
        "stiffening",
        "viscoelastic",
        "hysteresis",
        "partial-slip",
        "coupling",
        "dilation",
        "edge-clamp",
        "gain",
        "drift",
        "noise",
    ]
    assert {n for n, c in BUILTIN.items() if c.level == "camera"} == {"gain", "drift", "noise"}
    desc = describe()
    json.dumps(desc)
    assert [d["name"] for d in desc] == list(BUILTIN)
    vis = next(d for d in desc if d["name"] == "viscoelastic")
    assert vis["covariates"] == ["time_since_change"]
    tau = next(p for p in vis["params"] if p["name"] == "tau_r")
    assert (tau["lower"], tau["upper"], tau["unit"], tau["default"]) == (1e-3, 10.0, "s", 0.5)
    for d in desc:
        for p in d["params"]:
            assert p["lower"] is not None and p["upper"] is not None and p["unit"]
            assert p["lower"] <= p["default"] <= p["upper"]


# --- params errors -------------------------------------------------------------------------------
def test_out_of_range_param_names_effect_field_range_and_value() -> None:
    with pytest.raises(EffectError) as err:
        resolve([{"name": "gain"}, {"name": "viscoelastic", "params": {"tau_r": 50}}])
    assert str(err.value) == (
        "sensor.effects[1] (viscoelastic).params.tau_r: expected 0.001 ≤ value ≤ 10 (s), found 50"
    )
    with pytest.raises(EffectError, match=r"noise\).params.dropout: expected 0 ≤ value ≤ 0.5, found -0.1"):
        resolve([{"name": "noise", "params": {"dropout": -0.1}}])
    bad_type = r"params.u_max: expected a float with 1e-05 ≤ value ≤ 0.05 \(m\), found 'big'"
    with pytest.raises(EffectError, match=bad_type):
        resolve([{"name": "stiffening", "params": {"u_max": "big"}}])
    with pytest.raises(EffectError, match="found nan"):
        resolve([{"name": "hysteresis", "params": {"c": float("nan")}}])


def test_unknown_names_and_extra_keys_are_rejected() -> None:
    with pytest.raises(EffectError) as err:
        resolve([{"name": "viscoelasticity"}])
    assert "unknown effect 'viscoelasticity'" in str(err.value)
    assert all(n in str(err.value) for n in BUILTIN)
    with pytest.raises(EffectError, match=r"\(coupling\).params.sigma: unknown parameter, expected one of w, ell"):
        resolve([{"name": "coupling", "params": {"sigma": 1.0}}])
    with pytest.raises(EffectError, match="unknown key"):
        resolve([{"name": "coupling", "parms": {}}])
    with pytest.raises(EffectError, match="listed twice"):
        resolve([{"name": "gain"}, {"name": "gain"}])


# --- plugins -------------------------------------------------------------------------------------
PLUGIN = '''
import numpy as np
from physics.effects.base import Effect, EffectParams, param
from physics.effects.camera import Gain  # imported, not defined here: must not be re-registered


class Offset(Effect):
    """Constant offset of the depth."""

    name = "depth-offset"
    level = "camera"
    signature = "constant depth residual"
    covariates = ()

    class Params(EffectParams):
        dz: float = param(1e-4, -1e-3, 1e-3, "m", "depth offset")

    def apply(self, field, state, params):
        out = field.copy()
        out[..., 2] += params.dz
        return out
'''


def test_plugin_is_loaded_validated_and_applied(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "scf_plugin_ok.py").write_text(PLUGIN)
    (tmp_path / "scf_plugin_clash.py").write_text(PLUGIN.replace('"depth-offset"', '"gain"'))
    (tmp_path / "scf_plugin_empty.py").write_text("X = 1\n")
    (tmp_path / "scf_plugin_scales.py").write_text(
        PLUGIN.replace("covariates = ()", "covariates = ()\n    channel_scales = ('dz',)")
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    registry = load_plugins(["scf_plugin_ok"])
    assert list(registry) == [*BUILTIN, "depth-offset"]
    effects = resolve([{"name": "depth-offset", "params": {"dz": 2e-4}}], registry)
    field, s = random_state()
    out = respond(s, effects, FilterConfig.off())
    np.testing.assert_allclose(out[..., 2] - field[..., 2], 2e-4, rtol=1e-9)
    with pytest.raises(EffectError, match=r"depth-offset\).params.dz: expected -0.001 ≤ value ≤ 0.001 \(m\)"):
        resolve([{"name": "depth-offset", "params": {"dz": 1.0}}], registry)
    with pytest.raises(EffectError, match="'gain' of Offset collides with physics.effects.camera.Gain"):
        load_plugins(["scf_plugin_clash"])
    with pytest.raises(EffectError, match="defines no concrete Effect"):
        load_plugins(["scf_plugin_empty"])
    with pytest.raises(EffectError, match=r"channel_scales must name 3 Params fields .* found \('dz',\)"):
        load_plugins(["scf_plugin_scales"])
    with pytest.raises(EffectError, match=r"sensor.plugins\[0\] \(scf_no_such_module\): cannot import"):
        load_plugins(["scf_no_such_module"])


# --- physics of each effect ----------------------------------------------------------------------
def step_state(t: np.ndarray, t_step: float, tau0: float) -> SensorState:
    traction = np.zeros((len(t), 2, MARKERS, 2))
    traction[t >= t_step, :, :, 0] = tau0
    return make_state(np.full((len(t), 2, MARKERS), REST_P), traction, t=t)


def fitted_time_constant(t: np.ndarray, u: np.ndarray, final: float, after: float) -> float:
    keep = (t > after) & (final - u > 1e-6 * final)
    slope = np.polyfit(t[keep], np.log(final - u[keep]), 1)[0]
    return -1.0 / slope


@pytest.mark.parametrize("uniform", [True, False])
def test_viscoelastic_load_step_relaxes_with_tau_r(uniform: bool) -> None:
    rng = np.random.default_rng(0)
    t = np.arange(300) * 0.01 if uniform else np.cumsum(rng.uniform(0.005, 0.015, 300))
    tau0, tau_r, g = 0.05, 0.4, 0.35
    s = step_state(t, 0.5, tau0)
    field = PAD.markers_from_loads(s.pressure, s.traction)
    u = run("viscoelastic", field, s, g=g, tau_r=tau_r)[:, 0, 17, 0]
    final = tau0 / PAD.k_t
    assert fitted_time_constant(t, u, final, after=0.52) == pytest.approx(tau_r, rel=0.02)
    assert np.array_equal(u[t < 0.49], np.zeros((t < 0.49).sum()))
    first = np.argmax(t >= 0.5)
    assert (1 - g) * final <= u[first] < final  # instantaneous part jumps at once
    assert np.all(np.diff(u[first:]) > 0)


def reference_lowpass(x: np.ndarray, t: np.ndarray, tau: float) -> np.ndarray:
    """tau y' = x - y solved exactly for x linear between samples, one step at a time."""
    y = [x[0]]
    for k in range(1, len(t)):
        h = t[k] - t[k - 1]
        a = np.exp(-h / tau)
        m = (x[k] - x[k - 1]) / h  # ramp slope; particular solution x - m tau
        y.append(a * (y[-1] - x[k - 1] + m * tau) + x[k] - m * tau)
    return np.array(y)


@pytest.mark.parametrize("uniform", [True, False])
def test_lowpass_is_the_exact_exponential_integrator(uniform: bool) -> None:
    rng = np.random.default_rng(1)
    t = np.arange(50) * 0.02 if uniform else np.cumsum(rng.uniform(0.01, 0.03, 50))
    x = rng.standard_normal((50, 2, 3))
    np.testing.assert_allclose(first_order_lowpass(x, t, 0.1), reference_lowpass(x, t, 0.1), rtol=1e-10, atol=1e-12)
    const = np.full((50, 2, 3), 0.4)
    np.testing.assert_allclose(first_order_lowpass(const, t, 0.1), const, rtol=1e-12)  # starts relaxed


def test_stiffening_saturates_at_u_max() -> None:
    u_max, e_max = 1e-3, 5e-4
    mags = np.linspace(0, 5 * u_max, 101)
    direction = np.array([0.6, -0.8])
    field = np.zeros((101, 2, MARKERS, 3))
    field[..., :2] = mags[:, None, None, None] * direction
    field[..., 2] = 1e-3 + 0.5 * mags[:, None, None]  # rest depth 1 mm, then deeper
    s = make_state(np.full((101, 2, MARKERS), REST_P))
    out = run("stiffening", field, s, u_max=u_max, e_max=e_max)
    mag = np.linalg.norm(out[:, 0, 0, :2], axis=-1)
    assert np.all(np.diff(mag) > 0) and np.all(mag < u_max)
    assert mag[1] == pytest.approx(mags[1], rel=1e-3)  # ≈ linear for |u| << u_max
    np.testing.assert_allclose(out[1:, 0, 0, :2] / mag[1:, None], np.broadcast_to(direction, (100, 2)))
    de = out[:, 0, 0, 2] - 1e-3
    assert out[0, 0, 0, 2] == 1e-3 and np.all(np.diff(de) > 0) and np.all(de < e_max)


def test_hysteresis_shifts_a_ramp_by_c_times_slope() -> None:
    t = np.arange(40) / 30.0
    slope, c = 3e-3, 0.05
    field = np.zeros((40, 2, MARKERS, 3))
    field[..., 0] = slope * t[:, None, None]
    field[..., 1] = -slope * t[:, None, None]  # unloading branch lags the other way
    s = make_state(np.full((40, 2, MARKERS), REST_P), t=t)
    out = run("hysteresis", field, s, c=c)
    np.testing.assert_allclose(out[..., 0], field[..., 0] - c * slope, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(out[..., 1], field[..., 1] + c * slope, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(out[..., 2], 0.0)


def slip_state(ratio: float, mu: float) -> SensorState:
    """Pad 0: pressure on a disc of radius 5 mm, uniform traction along x with F_t = ratio * mu * F_n."""
    r = np.linalg.norm(marker_grid(), axis=1)
    p = np.where(r <= 5e-3, 0.4 * (1 - (r / 6e-3) ** 2), 0.0)
    pressure = np.broadcast_to(p, (1, 2, MARKERS)).copy()
    traction = np.zeros((1, 2, MARKERS, 2))
    traction[0, 0, :, 0] = ratio * mu * p.sum() / MARKERS
    return make_state(pressure, traction)


def test_partial_slip_from_stick_to_full_sliding() -> None:
    mu = 0.6
    loaded = slip_state(0.0, mu).pressure[0, 0] > 0
    assert 0 < loaded.sum() < MARKERS
    s0 = slip_state(0.0, mu)
    field0 = PAD.markers_from_loads(s0.pressure, s0.traction)
    assert np.array_equal(run("partial-slip", field0, s0, mu=mu), field0)  # F_t = 0: nothing changes
    limit = mu * s0.pressure[0, 0] / PAD.k_t
    counts = []
    for ratio in (0.3, 0.7, 0.95, 1.0 + 1e-6):
        s = slip_state(ratio, mu)
        field = PAD.markers_from_loads(s.pressure, s.traction)
        out = run("partial-slip", field, s, mu=mu)
        saturated = np.isclose(out[0, 0, :, 0], limit, rtol=1e-12) & loaded & (field[0, 0, :, 0] != limit)
        counts.append(saturated.sum())
        r = s.contact_distance[0, 0]
        if 0 < saturated.sum() < loaded.sum():  # slip starts at the rim: slipping markers lie farthest out
            assert r[saturated].min() >= r[loaded & ~saturated].max()
        assert np.array_equal(out[0, 0, ~loaded], field[0, 0, ~loaded])  # no contact, no friction law
        np.testing.assert_allclose(out[0, 0, :, 1], 0.0)  # along the net shear direction
        np.testing.assert_array_equal(out[..., 2], field[..., 2])
    assert counts == sorted(counts) and counts[0] < counts[-1] == loaded.sum()


def test_coupling_moves_markers_outside_the_patch() -> None:
    s = make_state(np.full((1, 2, MARKERS), REST_P))
    field = np.zeros((1, 2, MARKERS, 3))
    field[0, 0, CENTRE, 0] = 1e-3
    out = run("coupling", field, s, w=0.4, ell=2e-3)
    row3 = out[0, 0, 3 * COLS + 4 : 3 * COLS + 9, 0]  # along row 3 from the loaded marker to the edge
    assert row3[0] == pytest.approx(0.6e-3)
    assert np.all(row3[1:] > 0) and np.all(np.diff(row3) < 0)
    assert np.all(out[0, 0, :, 0] > 0) and not out[0, 1].any()  # every marker of that pad moves; not the other
    uniform = np.broadcast_to([2e-4, -1e-4, 3e-3], (1, 2, MARKERS, 3)).copy()
    np.testing.assert_allclose(run("coupling", uniform, s, w=0.7, ell=3e-3), uniform, rtol=1e-12)


def test_dilation_is_radial_outward_and_proportional_to_the_load_increase() -> None:
    r = np.linalg.norm(marker_grid(), axis=1)
    bump = 0.05 * np.exp(-((r / 4e-3) ** 2))  # symmetric about the pad centre
    pressure = REST_P + np.array([0.0, 1.0, 2.0])[:, None, None] * np.broadcast_to(bump, (1, 2, MARKERS))
    s = make_state(pressure)
    field = PAD.markers_from_loads(s.pressure, s.traction)
    out = run("dilation", field, s, nu_eff=0.3, ell_d=2e-3)
    du = out[..., :2] - field[..., :2]
    assert not du[0].any()  # no load increase, no dilation
    xy = marker_grid()
    off_centre = r > 0
    cross = du[1, 0, :, 0] * xy[:, 1] - du[1, 0, :, 1] * xy[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-18)
    assert np.all((du[1, 0, off_centre] * xy[off_centre]).sum(axis=-1) > 0)  # outward
    np.testing.assert_allclose(du[2], 2.0 * du[1], rtol=1e-12, atol=1e-16)
    expected = 0.3 * bump / PAD.k_t * (1 - np.exp(-r / 2e-3))
    np.testing.assert_allclose(np.linalg.norm(du[1, 0], axis=-1), expected, rtol=1e-9, atol=1e-16)
    np.testing.assert_array_equal(out[..., 2], field[..., 2])


def test_edge_clamp_reduces_the_border_most() -> None:
    s = make_state(np.full((2, 2, MARKERS), REST_P))
    field = np.broadcast_to([1e-3, 5e-4, 2e-3], (2, 2, MARKERS, 3)).copy()
    field[1, ..., 2] += 1e-3  # second frame presses 1 mm deeper
    out = run("edge-clamp", field, s, ell_b=1e-3)
    factor = out[0, 0, :, 0] / 1e-3
    np.testing.assert_allclose(factor, 1 - np.exp(-edge_distance() / 1e-3))
    assert factor.argmin() == 0 and factor[0] == pytest.approx(1 - np.exp(-PITCH / 2 / 1e-3))  # corner: half a pitch
    assert factor[CENTRE] > 0.999 and factor[CENTRE] == factor.max()
    assert edge_distance()[CENTRE] == pytest.approx(3.5 * PITCH)
    np.testing.assert_array_equal(out[0, ..., 2], field[0, ..., 2])  # rest depth stays
    np.testing.assert_allclose(out[1, 0, :, 2] - 2e-3, 1e-3 * factor)


def test_gain_is_exactly_the_linear_map() -> None:
    field, s = random_state()
    sx, sy, sz, th = 1.2, 0.8, 1.1, 0.3
    out = run("gain", field, s, s_x=sx, s_y=sy, s_z=sz, theta=th)
    m = np.diag([sx, sy]) @ np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    np.testing.assert_allclose(out[..., :2], np.einsum("ij,tsmj->tsmi", m, field[..., :2]), rtol=1e-13)
    np.testing.assert_allclose(out[..., 2], sz * field[..., 2], rtol=1e-15)
    unit = np.zeros((1, 2, MARKERS, 3))
    unit[..., 0] = 1.0
    np.testing.assert_allclose(run("gain", unit, s, theta=th)[0, 0, 0], [np.cos(th), np.sin(th), 0.0])


def test_drift_is_linear_in_session_time() -> None:
    n = 50
    st_ = 1000.0 + 60.0 * np.arange(n)
    s = make_state(np.full((n, 2, MARKERS), REST_P), session_time=st_)
    field = np.broadcast_to([1e-3, -2e-3, 4e-3], (n, 2, MARKERS, 3)).copy()
    a, bx, by, bz = 5e-5, 1e-7, -2e-7, 3e-7
    out = run("drift", field, s, gain_rate=a, offset_rate_x=bx, offset_rate_y=by, offset_rate_z=bz)
    expected = (1 + a * st_)[:, None, None, None] * field + st_[:, None, None, None] * np.array([bx, by, bz])
    np.testing.assert_allclose(out, expected, rtol=1e-13)
    np.testing.assert_allclose(np.diff(out, 2, axis=0), 0.0, atol=1e-15)  # straight line in t_s


def test_noise_sigma_and_dropout_rate_match() -> None:
    n, sigma, p = 2000, 3e-5, 0.05
    rng = np.random.default_rng(9)
    s = make_state(np.full((n, 2, MARKERS), REST_P), seed=11)
    field = rng.standard_normal((n, 2, MARKERS, 3)) * 1e-3
    out = run("noise", field, s, sigma=sigma, dropout=p)
    repeated = np.all(out[1:] == out[:-1], axis=-1)  # a dropout repeats the previous reported value
    count = repeated.size
    assert abs(repeated.mean() - p) < 3 * np.sqrt(p * (1 - p) / count)
    assert not np.array_equal(out[0], out[1])
    kept = np.concatenate([np.ones((1, 2, MARKERS), bool), ~repeated])  # frame 0 never drops
    resid = (out - field)[kept]
    assert abs(resid.std() - sigma) < 3 * sigma / np.sqrt(2 * resid.size)
    assert abs(resid.mean()) < 3 * sigma / np.sqrt(resid.size)
