"""The rig's pads as a nuisance per episode (physics/diagnose/pads.py): a replay drives the model's nominal pads,
the rig's differ by episode, and partial slip, which reads the forces, must be fitted with them profiled."""

from __future__ import annotations

import numpy as np
import pytest

from physics.diagnose.episodes import Episode, observed
from physics.diagnose.fit import Evaluator, baseline, fit_candidate, fit_with_pads, group_folds
from physics.diagnose.pads import PadSpread, at_pads, pad_dependent, pads_of
from physics.effects import BUILTIN
from physics.effects.base import Applied
from physics.pads import PadModel
from physics.sensor import FilterConfig, respond
from tests.diagnose import hidden as H

SPREAD = PadSpread((3.0, 5.0), (2.0, 5.0))  # the default scene ranges, whose middle the replay drives
OFF = FilterConfig.off()


def test_at_pads_gives_the_replays_loads_through_other_pads() -> None:
    nominal = H.PAD  # normal ratio 4, preload 3.5 N: the hidden states' pads
    rig = PadModel.from_overall(1450.0, 2.0, 3.2, 4.6, 0.005)
    delta = np.random.default_rng(0).normal(scale=[3e-4, 3e-4, 2e-4, 1e-2, 1e-2, 1e-2], size=(12, 6))
    loads = {}
    for name, pad in (("nominal", nominal), ("rig", rig)):
        p, tau = pad.marker_loads(delta)
        loads[name] = (p, tau)
    ld = H.Loads(np.arange(12) / 30.0, np.arange(12) / 30.0, *loads["nominal"], np.ones(12, dtype=np.int8))
    ep = at_pads(Episode(ld.state(), np.zeros((12, 2, 63, 3))), 3.2, 4.6)
    np.testing.assert_allclose(ep.state.pressure, loads["rig"][0], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(ep.state.traction, loads["rig"][1])
    np.testing.assert_allclose(pads_of(ep), [3.2, 4.6], rtol=1e-12)


def _drag_world(mu: float, n: int = 8) -> tuple[list[Episode], np.ndarray]:
    """Drags whose rig pads are drawn per episode within SPREAD, handed over at the nominal pads (a replay)."""
    rng = np.random.default_rng(5)
    true = rng.uniform(SPREAD.lower, SPREAD.upper, size=(n, 2))
    link = [Applied(BUILTIN["partial-slip"](), BUILTIN["partial-slip"].Params(mu=mu))]
    eps = []
    for i, ld in enumerate(H.session(3, "drag", n_episodes=n)):
        state = ld.state(i)
        nominal = Episode(state, np.zeros((state.frames, 2, 63, 3)), name=f"ep{i}")
        rig = at_pads(nominal, *true[i]).state
        measured = respond(rig, link, OFF) + H.SIGMA * rng.standard_normal(nominal.measured.shape)
        eps.append(Episode(state, measured, name=f"ep{i}"))
    return eps, true


def test_only_effects_that_read_the_forces_depend_on_the_pads() -> None:
    eps, _ = _drag_world(0.4, n=3)
    dependent = {
        n
        for n in ("partial-slip", "dilation", "stiffening", "viscoelastic", "coupling", "gain", "drift")
        if pad_dependent(BUILTIN[n], eps, SPREAD)
    }
    assert dependent == {"partial-slip", "dilation"}


@pytest.fixture(scope="module")
def fits() -> dict:
    eps, true = _drag_world(0.4)
    meas = [observed(e, OFF) for e in eps]
    ev = Evaluator(eps, meas, [], OFF)
    folds = group_folds(len(eps), 4, 0)
    base_stats, base = baseline(ev, folds)
    args = (ev, BUILTIN["partial-slip"], folds, 30, base_stats, 0.02)
    return {"base": base, "true": true, "nominal": fit_candidate(*args), "profiled": fit_with_pads(*args, SPREAD)}


def test_partial_slip_at_the_replays_pads_does_not_hold_out_and_with_them_profiled_does(fits: dict) -> None:
    """One global mu at the nominal pads does not hold out from some episodes to the others (the rig's friction
    limit is mu p_rig / k_t, its onset F_t / (mu F_n) with the rig's preload); with each episode's pads profiled
    partial slip removes most of the held-out error."""
    base, nominal, profiled = (
        float(np.mean(fits[k] if k == "base" else fits[k].heldout_mse)) for k in ("base", "nominal", "profiled")
    )
    assert nominal > 0.8 * base
    assert profiled < 0.2 * base
    assert abs(fits["profiled"].params.mu - 0.4) < 0.1  # mu is identified only up to the pads' scale (docs)
    assert fits["profiled"].pads.shape == (8, 2) and fits["nominal"].pads is None
    assert np.all((fits["profiled"].pads >= SPREAD.lower) & (fits["profiled"].pads <= SPREAD.upper))


def test_the_stage_passes_the_scene_ranges_whose_middle_the_replay_drives() -> None:
    from physics.scene import middle_pad
    from schemas.params import Params
    from stages.common import scene_config
    from stages.diagnose import pad_spread

    p = Params()
    spread = pad_spread(p)
    assert spread.normal_ratio == tuple(p.scene.ranges.normal_ratio) and spread.preload == tuple(p.scene.ranges.preload)
    pad = middle_pad(scene_config(p.scene).ranges, 0.005)  # the replay's pads: the middle of the spread
    np.testing.assert_allclose([pad.k_n / pad.k_t, pad.preload], (spread.lower + spread.upper) / 2)
