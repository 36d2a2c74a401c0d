"""Look-alike entries (physics/diagnose/lookalikes.py): the pair, why, and the experiment that separates them."""

from __future__ import annotations

from physics.diagnose.lookalikes import EXPERIMENTS, experiment, lookalike
from physics.effects import BUILTIN


def test_the_slip_stiffening_pair_names_the_experiment_that_separates_them() -> None:
    text = experiment("stiffening", "partial-slip", BUILTIN)
    assert text == experiment("partial-slip", "stiffening", BUILTIN)  # unordered
    assert "normal loads" in text and "calibration" in text


def test_pairs_without_an_entry_get_their_signatures() -> None:
    assert frozenset({"hysteresis", "edge-clamp"}) not in EXPERIMENTS
    text = experiment("hysteresis", "edge-clamp", BUILTIN)
    assert BUILTIN["hysteresis"].signature in text and BUILTIN["edge-clamp"].signature in text


def test_entry() -> None:
    records = {"stiffening": {"heldout_gain": 0.16}, "partial-slip": {"heldout_gain": 0.87}}
    e = lookalike("stiffening", "partial-slip", "rival", records, BUILTIN, p_best_better=0.54)
    assert e["pair"] == ["partial-slip", "stiffening"] and e["passed"] == "stiffening"
    assert e["text"] == "ambiguous: stiffening or partial-slip" and e["p_best_better"] == 0.54
    m = lookalike("stiffening", "partial-slip", "misfit", records, BUILTIN, per_episode_share=7.6)
    assert "varying by episode" in m["text"] and "each tool" in m["experiment"]
