"""What is left after the accepted effects (physics/diagnose/residual.py): the residual verdict against the noise
floor's own spread, and the near-misses — candidates that lower the final held-out error but missed a test."""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import numpy as np
from typer.testing import CliRunner

from commands.cli import app
from physics.diagnose.residual import floor_interval, near_misses, step_tests, verdict
from physics.effects import BUILTIN
from tests.diagnose.test_hidden_effects import make_episodes

FLOOR = 2.0e-5
INTERVAL = (1.96e-5, 2.04e-5)
PLANTED_U_MAX = 3.0e-4  # tests/diagnose/hidden.py WORLDS["stiffening"]


def test_a_residual_well_above_the_floor_is_not_nothing_left_and_says_how_much() -> None:
    v = verdict(7.4e-5, FLOOR, INTERVAL, "nothing passed", [])
    assert not v["nothing_left"]
    assert np.isclose(v["ratio"], 3.7) and np.isclose(v["above_floor"], 5.4e-5)
    assert np.isclose(v["excess_rms"], np.sqrt(7.4e-5**2 - FLOOR**2))
    assert v["text"].startswith("left:") and "3.70×" in v["text"] and "54.00 µm above" in v["text"]


def test_a_residual_within_the_floor_s_spread_is_nothing_left() -> None:
    for final in (2.03e-5, 1.9e-5):  # inside the interval, and below it (the floor overestimated)
        v = verdict(final, FLOOR, INTERVAL, "nothing passed", [])
        assert v["nothing_left"] and v["text"].startswith("nothing left") and v["excess_rms"] >= 0.0
    assert not verdict(2.05e-5, FLOOR, INTERVAL, "nothing passed", [])["nothing_left"]  # just past its top


def test_the_floor_interval_holds_the_floor_and_grows_with_the_episodes_spread() -> None:
    rng = np.random.default_rng(0)
    same = floor_interval(np.full(10, FLOOR**2), FLOOR, 500, rng)
    assert np.allclose(same, FLOOR)  # episodes that agree pin the floor down
    narrow = floor_interval(FLOOR**2 * rng.uniform(0.98, 1.02, 10), FLOOR, 500, np.random.default_rng(1))
    wide = floor_interval(FLOOR**2 * rng.uniform(0.7, 1.3, 10), FLOOR, 500, np.random.default_rng(1))
    assert narrow[0] < FLOOR < narrow[1] and wide[0] < narrow[0] and wide[1] > narrow[1]
    assert floor_interval(np.zeros(4), 0.0, 100, rng) == (0.0, 0.0)  # noise-free data: no spread, no NaN


def _record(name: str, gain: float, p: float, step: int = 2, verdict: str = "rejected") -> dict[str, Any]:
    base = 4.0e-5
    return {
        "name": name,
        "params": {"x": 0.5},
        "heldout_gain": gain,
        "gain_ci": [gain - 0.1, gain + 0.1],
        "p_value": p,
        "verdict": verdict,
        "step": step,
        "heldout_rmse": base * np.sqrt(1.0 - gain),
    }


def test_near_misses_list_what_lowers_the_error_and_missed_a_test_by_gain() -> None:
    recs = {
        "a-slip": _record("a-slip", 0.45, 0.04),  # lowers it a lot, misses Holm
        "b-drift": _record("b-drift", 0.01, 0.001),  # lowers it, below min_gain
        "c-worse": _record("c-worse", -0.05, 0.9),  # raises it: no near-miss
        "d-pair": _record("d-pair", 0.30, 1e-6, verdict="ambiguous"),
    }
    passed = {"a-slip": False, "b-drift": True, "c-worse": False, "d-pair": True}
    tests = step_tests(recs, passed, 0.05, 0.02)
    lookalikes = [{"pair": ["d-pair", "e-old"], "why": "collinear", "step": 2}]
    old = _record("e-old", 0.9, 1e-9, step=1, verdict="accepted")
    misses = near_misses([old, *recs.values()], tests, lookalikes, 4.0e-5, step=2)
    assert [m["name"] for m in misses] == ["a-slip", "d-pair", "b-drift"]  # by held-out gain; no c-worse, no e-old
    slip = misses[0]
    assert slip["missed"] == ["p_value"] and slip["p_value"] == 0.04 and slip["params"] == {"x": 0.5}
    assert slip["holm_threshold"] == 0.05 / 2  # its rank among the four p-values: second
    assert np.isclose(slip["heldout_change"], 4.0e-5 * (np.sqrt(0.55) - 1.0))
    assert np.isclose(slip["heldout_change_pct"], 100.0 * (np.sqrt(0.55) - 1.0))
    assert slip["command"] == "scf effects add a-slip" and "p = 0.04" in slip["why"]
    assert misses[1]["missed"] == ["ambiguous"] and "e-old (collinear)" in misses[1]["why"]
    assert misses[2]["missed"] == ["min_gain"]
    v = verdict(4.0e-5, FLOOR, INTERVAL, "nothing passed", misses)
    assert v["near_misses"] == 3 and "a-slip" in v["text"] and "scf effects add a-slip" in v["text"]


@functools.cache
def _stiffening_world(alpha: float) -> dict[str, Any]:
    """The hidden stiffening world (seed 0) with three candidates; a tiny alpha makes the planted effect a
    near-miss: it is fitted right and lowers the held-out error, and fails Holm."""
    import physics.diagnose as engine
    from physics.sensor import FilterConfig

    registry = {n: BUILTIN[n] for n in ("stiffening", "drift", "edge-clamp")}
    return engine.diagnose(
        make_episodes("stiffening", 0),
        current=[],
        registry=registry,
        filters=FilterConfig.off(),
        config=engine.DiagnoseConfig(alpha=alpha),
    )


def test_a_planted_effect_that_misses_the_test_is_a_near_miss_and_the_residual_is_left() -> None:
    d = _stiffening_world(1e-12)
    assert d["accepted"] == [] and not d["unexplained"]["flag"]  # the silent stop this guards against
    r = d["residual"]
    assert not r["nothing_left"] and r["ratio"] > 2.0 and r["stopped"] == "nothing passed"
    assert np.isclose(r["final"], d["heldout_rmse"]["final"]) and r["noise_floor"] == d["heldout_rmse"]["noise_floor"]
    misses = {m["name"]: m for m in d["near_misses"]}
    stiff = misses["stiffening"]
    assert stiff["missed"] == ["p_value"] and stiff["heldout_change"] < 0 and stiff["heldout_gain"] > 0.5
    assert abs(stiff["params"]["u_max"] / PLANTED_U_MAX - 1.0) < 0.1
    assert stiff["p_value"] > stiff["holm_threshold"]
    cands = {c["name"]: c for c in d["candidates"]}
    assert stiff["params"] == cands["stiffening"]["params"]  # the search's own fit, not a refit
    raised = [n for n, c in cands.items() if c["heldout_gain"] <= 0]
    assert raised and not set(raised) & set(misses)  # edge-clamp raises the held-out error here: not listed


def test_with_the_planted_effect_accepted_nothing_is_left() -> None:
    d = _stiffening_world(0.05)
    assert d["accepted"] == ["stiffening"]
    r = d["residual"]
    assert r["nothing_left"] and r["floor_interval"][0] < r["noise_floor"] < r["floor_interval"][1]
    assert all(m["step"] == 1 and m["heldout_gain"] > 0 for m in d["near_misses"])


def test_show_prints_the_verdict_and_the_command_and_add_names_the_near_miss(workdir: Path) -> None:
    diag = workdir / "diagnose.json"
    diag.write_text(json.dumps(_stiffening_world(1e-12)))
    res = CliRunner().invoke(app, ["diagnose", "show", "--from", str(diag)])
    assert res.exit_code == 0, res.output
    assert "left:" in res.output and "scf effects add stiffening" in res.output
    res = CliRunner().invoke(app, ["effects", "add", "stiffening", "--from", str(diag)])
    assert res.exit_code == 0, res.output
    assert "near-miss" in res.output
    from pipeline.params import load_params

    (added,) = [e for e in load_params(workdir / "params.yaml").sensor.effects if e.name == "stiffening"]
    assert abs(added.params["u_max"] / PLANTED_U_MAX - 1.0) < 0.1
