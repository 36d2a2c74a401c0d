"""Acceptance of the diagnose engine on hidden worlds (docs/diagnose.md).

The worlds come from `tests/diagnose/hidden.py`, whose generators are deliberately independent of the
library's effect formulas: each planted effect is implemented there from its physical description, and
the engine is never told what was planted. A world is one recording session of 10-14 grasps at 30 Hz;
"measured" = 1.1 * planted(base) + N(0, (2e-5 m)^2). Each planted effect contributes 2-3 sigma RMS after
one refitted global gain (see `hidden.contribution` and test_generators.py).

Default run: seed 0 of six library worlds and of the other tests; the rest of the sweep is marked `slow`.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pytest

from physics.effects import BUILTIN, load_plugins, resolve
from physics.sensor import FilterConfig
from tests.diagnose import hidden as H

PLUGIN = "tests.diagnose.plugin_anisotropy"
#: library effects planted one at a time (world name == planted effect name)
LIBRARY_WORLDS = (
    "stiffening",
    "viscoelastic",
    "hysteresis",
    "partial-slip",
    "coupling",
    "dilation",
    "edge-clamp",
    "drift",
    "gain",
)
START_FACTOR = 2.0  # the uncorrected model starts at >= 2x the floor
END_FACTOR = 1.25  # after adding the fitted effect: <= 1.25x the floor
NULL_SEEDS = 20
NULL_MAX_FALSE = 1  # nothing accepted in at least 19 of 20 seeds


# --- helpers ---------------------------------------------------------------------------------------
def _engine() -> Any:
    """The engine module, imported lazily so a missing engine fails these tests and nothing else."""
    import physics.diagnose as engine

    return engine


def make_episodes(world: str, seed: int, **overrides: Any) -> list[Any]:
    engine = _engine()
    return [
        engine.Episode(state=h.state(seed * 1000 + i), measured=h.measured, category=h.category, name=h.name)
        for i, h in enumerate(H.make_world(world, seed, **overrides))
    ]


def run(
    episodes: Sequence[Any],
    current: Sequence[Mapping[str, Any]] = (),
    registry: Mapping[str, Any] = BUILTIN,
    seed: int = 0,
    search: bool = True,
) -> dict[str, Any]:
    """diagnose with the default config; search=False only scores the current model (its held-out RMSE)."""
    engine = _engine()
    config = engine.DiagnoseConfig(seed=seed) if search else engine.DiagnoseConfig(seed=seed, max_steps=0)
    return engine.diagnose(
        list(episodes),
        current=resolve(list(current), registry),
        registry=registry,
        filters=FilterConfig.off(),
        config=config,
    )


@functools.cache
def world_episodes(world: str, seed: int) -> list[Any]:
    return make_episodes(world, seed)


@functools.cache
def first_run(world: str, seed: int) -> dict[str, Any]:
    """diagnose on a world with nothing on (cached: the ranking test reuses it)."""
    return run(world_episodes(world, seed))


def summary(result: Mapping[str, Any]) -> str:
    """A compact account of a result for assertion messages."""
    rm = result.get("heldout_rmse", {})
    lines = [
        f"heldout_rmse model={rm.get('model', float('nan')):.3e} floor={rm.get('noise_floor', float('nan')):.3e}",
        f"accepted={result.get('accepted')} ambiguous={result.get('ambiguous')} "
        f"unexplained={result.get('unexplained')}",
    ]
    for c in result.get("candidates", []):
        lines.append(
            f"  {c['name']:>16s} gain={c.get('heldout_gain', float('nan')):+.4g} ci={c.get('gain_ci')} "
            f"p={c.get('p_value', float('nan')):.3g} {c.get('verdict')} params={c.get('params')}"
        )
    return "\n".join(lines)


def fitted(result: Mapping[str, Any], name: str) -> dict[str, Any]:
    for c in result["candidates"]:
        if c["name"] == name:
            return {"name": name, "params": dict(c["params"])}
    raise AssertionError(f"no candidate {name!r}\n{summary(result)}")


#: seed 0 of these in the default run; the rest (and every effect at three strengths and seeds) in the slow
#: planted-effect sweep (tests/diagnose/test_sweep.py) and the claims suite. Viscoelastic is also found end to end
#: by the diagnose stage's test, dilation and the gain by the sweep's default subset.
DEFAULT_RUN = ("partial-slip", "edge-clamp")


def _sweep(worlds: Sequence[str]) -> list[Any]:
    return [
        pytest.param(w, s, id=f"{w}-seed{s}", marks=[] if s == 0 and w in DEFAULT_RUN else [pytest.mark.slow])
        for w in worlds
        for s in (0, 1, 2)
    ]


# --- one library effect at a time ----------------------------------------------------------------
@pytest.mark.parametrize(("world", "seed"), _sweep(LIBRARY_WORLDS))
def test_planted_library_effect_is_found_and_closes_the_gap(world: str, seed: int) -> None:
    ((planted, _),) = H.WORLDS[world]["planted"]
    res = first_run(world, seed)
    rmse, floor = res["heldout_rmse"]["model"], res["heldout_rmse"]["noise_floor"]
    assert floor > 0, summary(res)
    assert rmse >= START_FACTOR * floor, f"the world should start at >= {START_FACTOR}x the floor\n{summary(res)}"
    assert res["candidates"][0]["name"] == planted, f"planted {planted!r} not ranked first\n{summary(res)}"
    assert res["candidates"][0]["verdict"] == "accepted", summary(res)
    assert res["accepted"][:1] == [planted], f"planted {planted!r} not accepted first\n{summary(res)}"

    # "effects add" with the fitted params, rerun on the same episodes
    again = run(world_episodes(world, seed), current=[fitted(res, planted)], search=False)
    new, floor2 = again["heldout_rmse"]["model"], again["heldout_rmse"]["noise_floor"]
    assert new <= END_FACTOR * floor2, (
        f"after adding {planted!r}: {new:.3e} > {END_FACTOR} x floor {floor2:.3e}\n{summary(again)}"
    )


# --- null world ------------------------------------------------------------------------------------
def test_null_world_accepts_nothing() -> None:
    false = {}
    for seed in range(NULL_SEEDS):
        res = run(make_episodes("null", seed), seed=seed)
        if res["accepted"]:
            false[seed] = summary(res)
    assert len(false) <= NULL_MAX_FALSE, (
        f"something accepted in {len(false)} of {NULL_SEEDS} noise-only seeds:\n"
        + "\n".join(f"seed {s}:\n{text}" for s, text in false.items())
    )


# --- an effect outside the library -------------------------------------------------------------------
def test_effect_outside_library_is_flagged_unexplained_by_load() -> None:
    res = first_run("load-anisotropy", 0)
    assert res["unexplained"]["flag"] is True, summary(res)
    assert res["unexplained"]["covariates"][:1] == ["load"], summary(res)
    # the gain accepted beside it is the mean of the load-dependent anisotropy: said so (docs/diagnose.md, look-alikes)
    absorbed = {a["effect"]: a for a in res["unexplained"]["lookalikes"]}
    for name in res["accepted"]:
        assert name in absorbed and absorbed[name]["covariate"] == "load", summary(res)


def test_plugin_effect_is_found_and_closes_the_gap() -> None:
    registry = load_plugins([PLUGIN])
    episodes = world_episodes("load-anisotropy", 0)
    res = run(episodes, registry=registry)
    assert "load-anisotropy" in res["accepted"], summary(res)
    current = [fitted(res, name) for name in res["accepted"]]
    again = run(episodes, current=current, registry=registry, search=False)
    new, floor = again["heldout_rmse"]["model"], again["heldout_rmse"]["noise_floor"]
    assert new <= END_FACTOR * floor, (
        f"after adding {res['accepted']}: {new:.3e} vs floor {floor:.3e}\n{summary(again)}"
    )


# --- a pair this data cannot tell apart ----------------------------------------------------------------
def test_confusable_pair_is_ambiguous_never_a_confident_wrong_name() -> None:
    """Viscoelastic with tau_r = 30 ms on slow smooth loads acts as u - g tau_r du/dt: a Kelvin-Voigt lag."""
    res = run(make_episodes("confusable", 0))
    pairs = {frozenset(p) for p in res["ambiguous"]}
    assert frozenset({"hysteresis", "viscoelastic"}) in pairs, summary(res)
    assert "hysteresis" not in res["accepted"], summary(res)


# --- order independence ----------------------------------------------------------------------------
def test_registry_order_does_not_change_the_ranking() -> None:
    world = "viscoelastic"
    reference = first_run(world, 0)
    names = list(BUILTIN)
    order = list(np.random.default_rng(11).permutation(names))
    if order == names:
        order = order[::-1]
    shuffled = {name: BUILTIN[name] for name in order}
    res = run(world_episodes(world, 0), registry=shuffled)
    assert [c["name"] for c in res["candidates"]] == [c["name"] for c in reference["candidates"]], (
        f"registry order {order}\nreference:\n{summary(reference)}\nshuffled:\n{summary(res)}"
    )
