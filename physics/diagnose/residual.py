"""What is left after the accepted effects: the residual verdict and the near-misses (docs/diagnose.md,
"What is left").

A residual's size is itself evidence. The search stops when no candidate passes its tests; that says nothing
of how much error is left. The verdict compares the final held-out RMSE with the noise floor's own spread, and
calls it "nothing left" only inside it; otherwise it says how much is left and which candidates came close.

The floor's spread: each episode's floor is drawn with that episode's own tracking σ (from its own rest
frames, `episode_sigmas`), and the episodes are resampled with replacement (physics/stats.py); the interval
is the pooled floor times the percentile interval of sqrt(mean resampled floor MSE / mean floor MSE). It holds
how well the data pin the floor down (σ's estimate, the episodes' own noise), not how the residual varies
over episodes: a residual that lives in a few episodes would widen an interval built from its own spread and
hide itself.

Near-misses are the candidates fitted against the final model (the step where the search stopped, when it
stopped because nothing passed or the best was ambiguous) that lower its held-out error and missed a test.
Nothing is refitted: these are the search's own records.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from physics.stats import LEVEL, holm_thresholds, percentile_interval, resample

#: why the forward selection stopped: the two where the last step's candidates were fitted against the final model
FITTED_AGAINST_FINAL = ("nothing passed", "ambiguous")
UM = 1e6  # the texts speak µm


def floor_interval(
    floor_mse: np.ndarray, floor: float, draws: int, rng: np.random.Generator, level: float = LEVEL
) -> tuple[float, float]:
    """The noise floor's interval: `floor` times the percentile interval of sqrt(mean floor MSE of the episodes
    drawn with replacement / mean floor MSE), `floor_mse` (E,) each episode's floor drawn with its own σ."""
    if floor_mse.mean() <= 0:  # noise-free data: the floor is 0, exactly
        return floor, floor
    idx = resample(len(floor_mse), draws, rng)
    spread = np.sqrt(floor_mse[idx].mean(axis=1) / floor_mse.mean())
    lo, hi = percentile_interval(spread, level)
    return floor * lo, floor * hi


def step_tests(
    records: Mapping[str, dict[str, Any]], passed: Mapping[str, bool], alpha: float, min_gain: float
) -> dict[str, dict[str, Any]]:
    """Per candidate of a step, the tests it passed or missed: Holm's (and the level its rank held it to) and
    min_gain."""
    levels = holm_thresholds({n: r["p_value"] for n, r in records.items()}, alpha)
    return {
        n: {"holm": bool(passed[n]), "holm_threshold": levels[n], "min_gain": r["heldout_gain"] >= min_gain}
        for n, r in records.items()
    }


def _missed(tests: dict[str, Any], partners: list[dict[str, Any]]) -> list[str]:
    """The tests a candidate missed, in the order the search applies them."""
    missed = [t for t, key in (("p_value", "holm"), ("min_gain", "min_gain")) if not tests[key]]
    if partners:
        missed.append("ambiguous")
    return missed or ["outranked"]  # it passed, but the step ended on a better candidate's ambiguity


def _why(rec: dict[str, Any], tests: dict[str, Any], missed: list[str], partners: list[dict[str, Any]]) -> str:
    parts = []
    if "p_value" in missed:
        below = rec["p_value"] <= tests["holm_threshold"]
        parts.append(
            f"p = {rec['p_value']:.2g}, "
            + ("Holm's step-down stopped before it" if below else f"Holm's level {tests['holm_threshold']:.2g}")
        )
    if "min_gain" in missed:
        parts.append(f"held-out gain {100 * rec['heldout_gain']:.2g} % below min_gain")
    for e in partners:
        other = next(n for n in e["pair"] if n != rec["name"])
        parts.append(f"ambiguous with {other} ({e['why']})")
    if missed == ["outranked"]:
        parts.append("passed, but the step ended ambiguous on a better candidate")
    return "; ".join(parts)


def near_misses(
    records: Iterable[dict[str, Any]],
    tests: Mapping[str, dict[str, Any]],
    lookalikes: list[dict[str, Any]],
    final: float,
    step: int,
) -> list[dict[str, Any]]:
    """The candidates of `step` (fitted against the final model, held-out RMSE `final`) not accepted whose
    held-out error is lower than the model's, by held-out gain: params, the change of held-out RMSE (m and %),
    p, the test(s) missed and why, and the command that switches one on."""
    out = []
    for rec in records:
        if rec["step"] != step or rec["verdict"] == "accepted" or rec["heldout_gain"] <= 0:
            continue
        partners = [e for e in lookalikes if e.get("step") == step and rec["name"] in e["pair"]]
        missed = _missed(tests[rec["name"]], partners)
        out.append(
            {
                "name": rec["name"],
                "params": rec["params"],
                "heldout_gain": rec["heldout_gain"],
                "gain_ci": rec["gain_ci"],
                "heldout_rmse": rec["heldout_rmse"],
                "heldout_change": rec["heldout_rmse"] - final,
                "heldout_change_pct": 100.0 * (rec["heldout_rmse"] / final - 1.0) if final > 0 else 0.0,
                "p_value": rec["p_value"],
                "holm_threshold": tests[rec["name"]]["holm_threshold"],
                "missed": missed,
                "why": _why(rec, tests[rec["name"]], missed, partners),
                "verdict": rec["verdict"],
                "step": step,
                "command": f"scf effects add {rec['name']}",
            }
        )
    return sorted(out, key=lambda r: (-r["heldout_gain"], r["name"]))


def verdict(
    final: float, floor: float, interval: tuple[float, float], stopped: str, misses: list[dict[str, Any]]
) -> dict[str, Any]:
    """The residual verdict: the final held-out RMSE against the floor and its interval; "nothing left" only
    within (or below) it, otherwise how much is left: µm above the floor, × the floor, and the RMS of the field
    beyond the noise, sqrt(final² − floor²)."""
    lo, hi = interval
    nothing = bool(final <= hi)
    ratio = final / floor if floor > 0 else float("inf")
    excess = float(np.sqrt(max(final**2 - floor**2, 0.0)))
    band = f"the noise floor {floor * UM:.2f} µm (95 % interval [{lo * UM:.2f}, {hi * UM:.2f}] µm)"
    if nothing:
        text = f"nothing left: the held-out RMSE {final * UM:.2f} µm ({ratio:.2f}× floor) is within {band}"
    else:
        text = (
            f"left: the held-out RMSE {final * UM:.2f} µm is {ratio:.2f}× {band}, {(final - floor) * UM:.2f} µm "
            f"above it (a field of {excess * UM:.2f} µm RMS beyond the noise)"
        )
    return {
        "final": final,
        "noise_floor": floor,
        "floor_interval": [lo, hi],
        "ratio": ratio,
        "above_floor": final - floor,
        "excess_rms": excess,
        "nothing_left": nothing,
        "stopped": stopped,
        "near_misses": len(misses),
        "text": text + "; " + _stop_text(stopped, misses),
    }


def _stop_text(stopped: str, misses: list[dict[str, Any]]) -> str:
    if stopped == "max_steps":
        return "the search stopped at diagnose.max_steps: no candidate was fitted against the final model"
    if stopped not in FITTED_AGAINST_FINAL:
        return "every library effect is on: no candidate was left to fit"
    if not misses:
        return f"the search stopped ({stopped}); no other candidate lowers the held-out error"
    best = misses[0]
    count = "1 near-miss lowers" if len(misses) == 1 else f"{len(misses)} near-misses lower"
    return (
        f"the search stopped ({stopped}); {count} the held-out error, the best {best['name']} by "
        f"{-best['heldout_change_pct']:.2g} % of its RMSE ({best['why']}): try `{best['command']}`"
    )
