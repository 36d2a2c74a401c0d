"""The pieces of diagnose against closed forms: gain statistics, noise floor, parameter cube, Holm, folds,
covariate bins and the flexible model of the residual."""

from __future__ import annotations

import numpy as np
import pytest

from physics.diagnose.episodes import Episode, noise_floor, noise_sigma
from physics.diagnose.evidence import bootstrap_gain, paired_p, relative_gain
from physics.diagnose.fit import Stats, group_folds
from physics.diagnose.space import ParamSpace
from physics.diagnose.structure import unexplained, where
from physics.effects import BUILTIN
from physics.pads import PadModel
from physics.sensor import FilterConfig
from physics.sensor_state import SensorState

PAD = PadModel.from_overall(1450.0, 2.0, 4.0, 3.5, 0.005)


def _state(frames: int, approach: int) -> SensorState:
    z = np.zeros((frames, 2, 63))
    phase = np.ones(frames, dtype=np.int8)
    phase[:approach] = 0
    t = np.arange(frames) / 30.0
    return SensorState(
        t=t,
        session_time=t,
        pressure=z + PAD.preload / 63,
        traction=np.zeros((frames, 2, 63, 2)),
        slip_velocity=np.zeros((frames, 2, 63, 2)),
        phase=phase,
        pad=PAD,
        rng=np.random.default_rng(0),
    )


def test_gain_statistics_give_the_direct_mse_and_the_least_squares_gain() -> None:
    rng = np.random.default_rng(0)
    ms = [rng.normal(size=(20, 5)) for _ in range(4)]
    fs = [m * 0.8 + rng.normal(scale=0.1, size=m.shape) for m in ms]
    s = Stats(
        np.array([np.mean(m * f) for m, f in zip(ms, fs, strict=True)]),
        np.array([np.mean(f * f) for f in fs]),
        np.array([np.mean(m * m) for m in ms]),
    )
    g = 1.3
    np.testing.assert_allclose(s.mse(g), [np.mean((m - g * f) ** 2) for m, f in zip(ms, fs, strict=True)], rtol=1e-12)
    idx = np.array([True, True, False, True])
    best = s.gain(idx)
    loss = lambda gg: sum(np.mean((ms[i] - gg * fs[i]) ** 2) for i in np.flatnonzero(idx))  # noqa: E731
    assert loss(best) < loss(best + 1e-3) and loss(best) < loss(best - 1e-3)


def test_noise_sigma_and_floor_match_white_noise() -> None:
    rng = np.random.default_rng(1)
    sigma = 2e-5
    eps = []
    for _ in range(6):
        st = _state(60, 20)
        eps.append(Episode(st, rng.normal(scale=sigma, size=(60, 2, 63, 3))))
    assert noise_sigma(eps) == pytest.approx(sigma, rel=0.05)
    # rest-referenced white noise: variance sigma^2 (1 + 1/n) outside the n rest frames, (1 - 1/n) inside
    n, t = 20, 60
    expected = sigma * np.sqrt(((t - n) * (1 + 1 / n) + n * (1 - 1 / n)) / t)
    assert noise_floor(eps, sigma, FilterConfig.off(), seed=0) == pytest.approx(expected, rel=0.02)


def test_fewer_than_three_episodes_cannot_be_cross_validated() -> None:
    from physics.diagnose import diagnose

    eps = [Episode(_state(30, 10), np.zeros((30, 2, 63, 3))) for _ in range(2)]
    with pytest.raises(ValueError, match="at least 3 measured episodes"):
        diagnose(eps, [], BUILTIN)


def test_noise_sigma_needs_rest_frames() -> None:
    st = _state(10, 1)
    with pytest.raises(ValueError, match="approach frames"):
        noise_sigma([Episode(st, np.zeros((10, 2, 63, 3)))])


@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_parameter_cube_round_trips_within_bounds(name: str) -> None:
    space = ParamSpace.of(BUILTIN[name])
    rng = np.random.default_rng(2)
    for u in [np.zeros(space.dim), np.ones(space.dim), *rng.random((5, space.dim))]:
        p = space.params(u)  # validates against the effect's own bounds
        np.testing.assert_allclose(space.unit(p), u, atol=1e-9)
    grid = space.grid()
    assert grid.shape[1] == space.dim and np.all((grid >= 0) & (grid <= 1))


def test_wide_positive_ranges_are_searched_on_a_log_scale() -> None:
    space = ParamSpace.of(BUILTIN["coupling"])  # w in [0, 1] linear, ell in [2e-4, 2e-2] log
    assert dict(zip(space.names, space.log, strict=True)) == {"w": False, "ell": True}
    assert space.params(np.array([0.5, 0.5])).ell == pytest.approx(2e-3)


def test_paired_test_gain_and_interval() -> None:
    rng = np.random.default_rng(3)
    before = rng.uniform(1, 2, 12)
    better = before * rng.uniform(0.4, 0.6, 12)
    assert paired_p(before, better) < 1e-6
    assert paired_p(before, before * rng.uniform(0.95, 1.05, 12)) > 0.01
    assert paired_p(better, before) > 0.99
    g = relative_gain(before, better)
    lo, hi = bootstrap_gain(before, better, 2000, np.random.default_rng(0))
    assert 0.4 < lo <= g <= hi < 0.6


def test_group_folds_deal_every_episode_once() -> None:
    f = group_folds(13, 5, seed=0)
    assert sorted(np.bincount(f)) == [2, 2, 3, 3, 3]
    np.testing.assert_array_equal(f, group_folds(13, 5, seed=0))
    assert group_folds(3, 5, seed=0).max() == 2  # never more folds than episodes


def test_where_bins_hold_the_rmse_of_their_values() -> None:
    x = np.repeat(np.arange(4.0), 10)
    sq = np.repeat([1.0, 4.0, 9.0, 16.0], 10)
    rows = where(sq, {"load": x, "marker_row": x}, bins=4)
    assert [r[2] for r in rows["marker_row"]] == [1.0, 2.0, 3.0, 4.0]
    assert rows["marker_row"][0][:2] == [-0.5, 0.5]
    assert rows["load"][-1][2] == pytest.approx(4.0)


def _covs(load: np.ndarray) -> dict[str, np.ndarray]:
    shape = load.shape
    rng = np.random.default_rng(4)
    return {
        "load": load,
        "marker_row": np.broadcast_to(np.arange(63) // 9, shape).astype(float),
        "session_time": rng.random(shape),
        "episode": np.zeros(shape),
    }


def test_flexible_model_finds_a_load_dependent_gain_and_nothing_in_noise() -> None:
    rng = np.random.default_rng(5)
    models, noise, structured, covs, times = [], [], [], [], []
    for _ in range(10):
        m = rng.normal(scale=1e-4, size=(30, 2, 63, 3))
        load = rng.random((30, 2, 63))
        n = rng.normal(scale=2e-5, size=m.shape)
        models.append(m)
        noise.append(n)
        structured.append(n + 0.3 * m * (load > 0.5)[..., None])  # gain error only on loaded markers
        covs.append(_covs(load))
        times.append(np.arange(30) / 30.0)
    folds = group_folds(10, 5, 0)
    null = unexplained(noise, models, times, covs, folds, 8, 0.05, 0.02)
    assert not null["flag"] and null["covariates"] == []
    found = unexplained(structured, models, times, covs, folds, 8, 0.05, 0.02)
    assert found["flag"] and found["covariates"][0] == "load"


def _loaded_state(seed: int, frames: int = 40, approach: int = 10) -> SensorState:
    """A press-and-drag on both pads: smooth random loads after `approach` rest frames."""
    rng = np.random.default_rng(seed)
    ramp = np.clip((np.arange(frames) - approach) / 10.0, 0.0, 1.0)[:, None, None]
    pressure = PAD.preload / 63 + ramp * rng.uniform(0.0, 0.2, (1, 2, 63))
    traction = ramp[..., None] * rng.normal(0.0, 0.05, (1, 2, 63, 2))
    st = _state(frames, approach)
    return SensorState(
        t=st.t,
        session_time=st.t + 60.0 * seed,
        pressure=pressure,
        traction=traction,
        slip_velocity=st.slip_velocity,
        phase=st.phase,
        pad=PAD,
        rng=np.random.default_rng(seed),
    )


def _episodes(chain: list, n: int = 6) -> list[Episode]:
    from physics.sensor import respond

    states = [_loaded_state(i) for i in range(n)]
    return [Episode(s, respond(s, chain, FilterConfig.off())) for s in states]


def test_channel_statistics_give_the_direct_mse_and_one_least_squares_scale_per_channel() -> None:
    from physics.diagnose.fit import ChannelStats

    rng = np.random.default_rng(6)
    ms = [rng.normal(size=(8, 2, 63, 3)) for _ in range(3)]
    fs = [m * [0.5, 1.5, 1.0] + rng.normal(scale=0.1, size=m.shape) for m in ms]
    s = ChannelStats(
        np.array([(m * f).reshape(-1, 3).sum(0) / m.size for m, f in zip(ms, fs, strict=True)]),
        np.array([(f * f).reshape(-1, 3).sum(0) / f.size for f in fs]),
        np.array([np.mean(m * m) for m in ms]),
    )
    g = np.array([1.1, 0.7, 0.9])
    np.testing.assert_allclose(s.mse(g), [np.mean((m - g * f) ** 2) for m, f in zip(ms, fs, strict=True)], rtol=1e-12)
    every = np.ones(3, dtype=bool)
    best = s.gain(every)
    np.testing.assert_allclose(
        best,
        [
            sum(np.sum(m[..., k] * f[..., k]) for m, f in zip(ms, fs, strict=True))
            / sum(np.sum(f[..., k] ** 2) for f in fs)
            for k in range(3)
        ],
        rtol=1e-12,
    )


def test_gain_fit_recovers_an_anisotropic_rotated_gain_exactly() -> None:
    """The gain's scales are solved in closed form at each rotation: on noiseless data the fit is the truth
    (up to the overall scale the base gain carries), where a search of all four params stopped short."""
    from physics.diagnose.episodes import observed
    from physics.diagnose.fit import Evaluator, baseline, fit_candidate

    Gain = BUILTIN["gain"]
    planted = Gain.Params(s_x=1.5, s_y=0.7, s_z=1.0, theta=0.3)
    eps = _episodes([(Gain(), planted)])
    ev = Evaluator(eps, [observed(e, FilterConfig.off()) for e in eps], [], FilterConfig.off())
    folds = group_folds(len(eps), 3, seed=0)
    base, _ = baseline(ev, folds)
    fit = fit_candidate(ev, Gain, folds, max_evals=40, base=base, screen=0.02)
    p = fit.params
    assert p.theta == pytest.approx(0.3, abs=2e-3)
    np.testing.assert_allclose(fit.gain * np.array([p.s_x, p.s_y, p.s_z]), [1.5, 0.7, 1.0], rtol=5e-3)
    assert fit.insample_gain > 0.999 and np.all(fit.heldout_mse < 1e-6 * base.c)


def test_gel_orders_move_the_new_effect_among_the_run_s_gel_effects_only() -> None:
    from physics.diagnose.fit import gel_orders

    st, di, co, ga = (BUILTIN[n]() for n in ("stiffening", "dilation", "coupling", "gain"))
    link = lambda e: (e, e.Params())  # noqa: E731
    names = lambda chain: [e.name for e, _ in chain]  # noqa: E731
    orders = gel_orders([link(co), link(di), link(ga), link(st)], first=1)  # coupling is the model's own
    assert [names(o) for o in orders] == [
        ["coupling", "dilation", "gain", "stiffening"],
        ["coupling", "stiffening", "dilation", "gain"],
    ]
    assert [names(o) for o in gel_orders([link(di), link(ga)], first=0)] == [["dilation", "gain"]]


def test_backfit_finds_the_sensor_s_order_of_two_gel_effects() -> None:
    """Stiffening before dilation (the world's order) cannot be fitted by dilation then stiffening: the
    backfit tries both and keeps the one that fits, at the planted params."""
    from physics.diagnose.episodes import observed
    from physics.diagnose.fit import Evaluator, backfit, chain_sse

    St, Di = BUILTIN["stiffening"], BUILTIN["dilation"]
    st, di = St.Params(u_max=3e-4, e_max=3e-4), Di.Params(nu_eff=0.07, ell_d=2e-3)
    eps = _episodes([(St(), st), (Di(), di)])
    ev = Evaluator(eps, [observed(e, FilterConfig.off()) for e in eps], [], FilterConfig.off())
    appended = [(Di(), Di.Params(nu_eff=0.09, ell_d=1.5e-3)), (St(), St.Params(u_max=5e-4, e_max=3e-4))]
    out = backfit(ev, appended, first=0, max_evals=40)
    assert [e.name for e, _ in out] == ["stiffening", "dilation"]
    assert chain_sse(ev, out) < 0.01 * chain_sse(ev, [])
