"""Look-alikes: candidates the data cannot tell apart, why, and the experiment that would separate them.

Two ways a step ends ambiguous instead of naming one effect (docs/diagnose.md, "Ambiguous"):

- **collinear**: the two fitted residual shapes are nearly collinear (|cos| >= `collinear`) and the best is
  not clearly better (the other reaches `close` of its gain, or the paired test does not separate them);
- **rival**: another candidate removes *more* held-out error than the one that passed the test, and the one
  that passed is not significantly better than it per episode. The passing one won on consistency, not on
  fit: it removes a little everywhere, the rival much more where its physics acts and less elsewhere (a
  partial slip whose onset the replayed loads place a little off in some episodes, against a stiffening
  that shaves a few per cent off every large shear). Naming the consistent one would hide the physics the
  rival points at behind a look-alike (docs/diagnose.md).

- **inconsistent**: another candidate removes more of the error in-sample (one set of params on all the
  episodes) than the one that passed, but does not hold out from some episodes to the others: its params
  would have to vary by episode. The one that passed carries only the share of it its shape fits everywhere
  (an anisotropic gain 3 % of a partial slip whose in-sample gain is 39 %).
- **misfit**: the best, after an effect accepted in this run, is what that effect would fit with params that
  vary by episode (a friction that differs by tool): its residual shape lies, episode by episode, in the
  span of the accepted effect's param derivatives. The accepted effect stays; the best is not named.

`EXPERIMENTS` holds, per pair, the recording that separates them (docs/diagnose.md, the look-alike table);
pairs without an entry get one built from the two effects' signatures and covariates.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from physics.effects.base import Effect

#: the separating experiment for the pairs the sweeps met (docs/diagnose.md, "Look-alikes")
EXPERIMENTS: dict[frozenset[str], str] = {
    frozenset(
        {"partial-slip", "stiffening"}
    ): "shear ramps at two or three normal loads (grip forces): partial slip follows F_t / (mu F_n) and starts "
    "at the contact's rim, so its onset moves to a larger shear when the normal load grows; stiffening "
    "follows the shear magnitude alone, at every marker alike. The calibration session loads shear at one "
    "grip (stacked weights on a held block): repeated at a second grip force it is such a ramp.",
    frozenset(
        {"viscoelastic", "hysteresis"}
    ): "step-and-hold at a high frame rate (a load step <= 5 ms recorded at 240 Hz, held >= 10 tau_r), or ramps "
    "at several rates: the solid relaxes during the hold and saturates with the rate, the lag does neither.",
    frozenset(
        {"stiffening", "gain"}
    ): "a load staircase (several load levels of one shape, e.g. the calibration's stacked weights): stiffening "
    "is sub-linear in the level, a gain linear.",
    frozenset(
        {"stiffening", "coupling"}
    ): "a load staircase: stiffening is sub-linear in the level, coupling linear; and a small indenter: "
    "coupling spreads displacement beyond the patch, stiffening does not.",
    frozenset(
        {"stiffening", "edge-clamp"}
    ): "a load staircase (stiffening sub-linear, edge-clamp linear) and presses placed over the pad "
    "(edge-clamp follows the distance to the border wherever the contact is).",
    frozenset(
        {"coupling", "edge-clamp"}
    ): "presses placed over the pad (centre, near each border, corners, a small indenter): edge-clamp follows "
    "the distance to the pad border wherever the contact is, coupling the distance from the contact.",
    frozenset(
        {"partial-slip", "coupling"}
    ): "shear ramps at two or three normal loads: slip moves with F_t / (mu F_n), coupling's spreading does not.",
    frozenset(
        {"drift", "gain"}
    ): "the same reference press repeated at the start, middle and end of a session: drift changes it, a gain "
    "does not.",
    frozenset(
        {"dilation", "partial-slip"}
    ): "pure-normal presses (no shear): only dilation shows radial in-plane displacement.",
}


def experiment(a: str, b: str, registry: Mapping[str, type[Effect]], why: str = "") -> str:
    """The recording that separates effects `a` and `b`: the table's, or one built from their signatures."""
    if why in ("misfit", "inconsistent"):
        return (
            f"episodes that repeat one load history with each tool (or pad) in turn: {b} with params that "
            f"differ by tool or episode explains the same residual as {a}; "
            + EXPERIMENTS.get(frozenset({a, b}), "the experiment that varies their covariates apart.")
        )
    known = EXPERIMENTS.get(frozenset({a, b}))
    if known:
        return known
    parts = []
    for n in (a, b):
        cls = registry.get(n)
        if cls is not None:
            parts.append(f"{n} ({cls.signature}; covariates {', '.join(cls.covariates)})")
    return (
        "episodes that vary what the two follow independently of each other: " + " vs ".join(parts) + "."
        if parts
        else "more varied episodes."
    )


def lookalike(
    best: str,
    other: str,
    why: str,
    records: Mapping[str, Mapping[str, Any]],
    registry: Mapping[str, type[Effect]],
    **evidence: float,
) -> dict[str, Any]:
    """One entry of diagnose.json's `lookalikes`: the pair, why it is ambiguous, the numbers, the experiment."""
    return {
        "pair": sorted([best, other]),
        "passed": best,
        "why": why,
        "heldout_gain": {n: float(records[n]["heldout_gain"]) for n in (best, other)},
        **{k: float(v) for k, v in evidence.items()},
        "text": (
            f"ambiguous: {best}, or {other} with params varying by episode"
            if why in ("misfit", "inconsistent")
            else f"ambiguous: {best} or {other}"
        ),
        "experiment": experiment(best, other, registry, why),
    }
