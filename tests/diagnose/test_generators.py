"""The hidden-world generators on their own (no diagnose engine needed).

Shapes, finiteness, rest before contact, the size of each planted effect (2-3 sigma RMS after one refitted
global gain), and that each independent generator is expressible by the library effect of the same name
(compared black-box through `physics.sensor.respond`; the library's code is not read here).
"""

from __future__ import annotations

import numpy as np
import pytest

from physics.effects import load_plugins, resolve
from physics.sensor import FilterConfig, respond
from tests.diagnose import hidden as H

PLANTED_WORLDS = [w for w, spec in H.WORLDS.items() if spec["planted"] and w != "confusable"]


def _seeds(seeds: tuple[int, ...] = (0, 1, 2)) -> list:
    return [pytest.param(s, id=f"seed{s}", marks=[pytest.mark.slow] if s else []) for s in seeds]


@pytest.mark.parametrize("style", list(H.STYLES))
def test_episodes_are_well_formed(style: str) -> None:
    eps = H.session(0, style)
    assert 10 <= len(eps) <= 14
    last = -np.inf
    for ld in eps:
        n = ld.frames
        assert 45 <= n <= 72
        assert ld.pressure.shape == (n, 2, 63) and ld.traction.shape == (n, 2, 63, 2)
        assert np.all(np.isfinite(ld.pressure)) and np.all(np.isfinite(ld.traction))
        assert np.allclose(np.diff(ld.t), 1 / H.FPS)
        assert ld.session_time[0] > last and np.all(np.diff(ld.session_time) > 0)
        last = ld.session_time[-1]
        approach, lift = ld.phase == 0, ld.phase == 2
        assert approach[:8].all() and approach.sum() >= 8 and lift[-3:].all()
        assert set(np.unique(ld.phase)) == {0, 1, 2}
        for rest in (approach, lift):
            assert np.all(ld.pressure[rest] == H.P_REST) and np.all(ld.traction[rest] == 0)
        loaded = ld.pressure.max(axis=0) > H.P_REST
        assert loaded.any(axis=-1).all()  # a patch on both pads
        u = np.abs(H.base_field(ld) - H.base_field(ld)[0]).max()
        assert 1e-4 < u < (4e-3 if style == "drag" else 2e-3)  # drags: shear up to 3 mm, F_t near mu F_n
        ld.state()  # builds a valid SensorState


@pytest.mark.parametrize("seed", _seeds())
@pytest.mark.parametrize("world", PLANTED_WORLDS)
def test_planted_effect_is_two_to_three_sigma(world: str, seed: int) -> None:
    c = H.contribution(world, seed)
    assert 2.0 <= c["rms_over_sigma"] <= 3.0, c


def test_confusable_world_is_confusable() -> None:
    """On the smooth world, the short-tau relaxation residual is nearly collinear with -du/dt (gain projected out)."""
    ((name, params),) = H.WORLDS["confusable"]["planted"]
    v, d, b = [], [], []
    for ld in H.session(0, "smooth"):
        f = H.base_field(ld)
        b.append(H._rest_removed(f, ld.phase).ravel())
        v.append(H._rest_removed(H.EFFECTS[name][1](f, ld, **params) - f, ld.phase).ravel())
        d.append(H._rest_removed(-H._time_derivative(f, ld.t), ld.phase).ravel())
    b, v, d = (np.concatenate(x) for x in (b, v, d))
    v, d = v - (v @ b) / (b @ b) * b, d - (d @ b) / (b @ b) * b
    assert abs(v @ d) / np.linalg.norm(v) / np.linalg.norm(d) > 0.98
    assert 0.5 < H.contribution("confusable", 0)["rms_over_sigma"] < 3.0


def test_null_world_is_noise_only() -> None:
    eps = H.make_world("null", 0)
    for h in eps:
        r = h.measured - H.GAIN * H.base_field(h.loads)
        assert abs(r.std() / H.SIGMA - 1) < 0.05


@pytest.mark.parametrize("world", [*PLANTED_WORLDS, "confusable"])
def test_generator_is_expressible_by_the_library(world: str) -> None:
    registry = load_plugins(["tests.diagnose.plugin_anisotropy"])
    spec = H.WORLDS[world]["planted"]
    effects = resolve([{"name": n, "params": dict(p)} for n, p in spec], registry)
    for ld in H.session(0, H.WORLDS[world]["style"], gap=H.WORLDS[world].get("gap", (20.0, 60.0)))[:3]:
        lib = H.GAIN * respond(ld.state(), effects, FilterConfig.off())
        np.testing.assert_allclose(lib, H.planted_field(ld, spec), rtol=0, atol=1e-3 * H.SIGMA)


def test_worlds_are_reproducible() -> None:
    a, b = H.make_world("dilation", 0), H.make_world("dilation", 0)
    assert all(np.array_equal(x.measured, y.measured) for x, y in zip(a, b, strict=True))
    c = H.make_world("dilation", 1)
    assert not np.array_equal(a[0].measured[:5], c[0].measured[:5]) or len(a) != len(c)
