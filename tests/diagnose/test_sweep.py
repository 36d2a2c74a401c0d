"""The planted-effect sweep (docs/diagnose-sweep.md): never a confident wrong name.

Every library effect alone at 1.5x, 3x and 10x the noise, physical strengths (partial slip mu 0.3-1.5 in
scraping drags), pipeline worlds (the clean world through measure and replay, three tool sets),
two smooth-load look-alikes, and pairs of library effects (tests/diagnose/sweep.py builds the worlds and
classifies the outcomes).
The default run holds a small subset (`sweep.quick_cases`); the full sweep is marked `slow`, and
`python -m tests.diagnose.sweep` writes its confusion matrix (docs/diagnose-sweep.md).
"""

from __future__ import annotations

import pytest

from tests.diagnose import sweep as S

#: outcomes the requirement allows: the planted effect named first, ambiguous with it, or (weak) nothing
ALLOWED = ("correct", "ambiguous", "missed")
#: known failures of the full sweep (docs/diagnose.md, "The planted-effect sweep"): strict xfail, so a fix shows
KNOWN: dict[str, str] = {}


def _check(case: S.Case) -> S.Outcome:
    o = S.run_case(case)
    text = f"{case.id}: {o.verdict} accepted={o.accepted} ambiguous={o.ambiguous} contrib={o.contrib} rmse={o.rmse}"
    assert o.verdict != "WRONG", f"confident wrong name {o.wrong}\n{text}"
    assert o.verdict in ALLOWED, text
    if o.must_detect:
        assert o.detected, f"planted effect missed at {case.strength:g} x sigma\n{text}"
    return o


def test_classify() -> None:
    assert S.classify(["a"], ["a"], []) == ("correct", "a", [])
    assert S.classify(["a"], ["a", "b"], []) == ("WRONG", "a", ["b"])  # a later wrong name is wrong too
    assert S.classify(["a"], ["b"], [["a", "b"]]) == ("WRONG", "b", ["b"])
    assert S.classify(["a"], [], [["a", "b"]]) == ("ambiguous", "ambiguous", [])
    assert S.classify(["a"], [], [["b", "c"]]) == ("ambiguous-other", "ambiguous", [])
    assert S.classify(["a"], [], []) == ("missed", "none", [])
    assert S.classify(["a", "b"], ["b", "a"], []) == ("correct", "b", [])
    assert S.classify(["a", "b"], ["b"], [["a", "c"]]) == ("correct", "b", [])
    assert S.classify([], [], []) == ("correct", "none", [])  # a null world: nothing named is right
    assert S.classify([], ["a"], []) == ("WRONG", "a", ["a"])
    assert S.classify([], [], [["a", "b"]]) == ("ambiguous-other", "ambiguous", [])


def test_world_and_physical_cases() -> None:
    w = S.world("mixed", [("partial-slip", {"mu": 0.4})], 101)
    assert w.id == "world-partial-slip-mixed-mu0.4-seed101" and w.names == ("partial-slip",)
    assert S.sigma_of(w, {}) == S.H.SIGMA
    # the world's contribution in floors: the model's held-out excess over the noise
    assert S.world_contribution(w, {"model": 5.0, "noise_floor": 1.0})["partial-slip"] == pytest.approx(24**0.5)
    assert S.world("mixed", [], 303).id == "world-null-mixed-none-seed303"
    p = S.physical("partial-slip", {"mu": 0.8}, 3)
    assert p.style == "drag" and S.sigma_of(p, {"partial-slip": 3.0}) == S.H.SIGMA
    o = S.Outcome(p, "missed", "none", [], [], [], {"partial-slip": 3.5}, S.H.SIGMA)
    assert o.must_detect and not o.detected
    assert not S.Outcome(p, "missed", "none", [], [], [], {"partial-slip": 2.0}, S.H.SIGMA).must_detect
    # report seeds are not the development seeds the engine's rules were worked out on
    assert not set(S.SEEDS) & {0, 1, 2} and not set(S.WORLD_SEEDS) & {101, 202} and len(S.SEEDS) >= 5
    assert {c.kind for c in S.full_cases()} == {"world", "physical", "single", "pair"}


def test_strength_is_the_planted_contribution_over_the_noise() -> None:
    case = S.single("hysteresis", 10.0, 0)
    contrib = S.contributions(case)
    sigma = S.sigma_of(case, contrib)
    assert contrib["hysteresis"] * S.H.SIGMA / sigma == pytest.approx(10.0)
    assert S.pair("viscoelastic", "partial-slip", 0).style == "broad"
    assert S.pair("drift", "hysteresis", 0).gap == S.LONG_GAP


@pytest.mark.parametrize("case", S.quick_cases(), ids=lambda c: c.id)
def test_sweep_subset_never_names_a_wrong_effect(case: S.Case) -> None:
    _check(case)


@pytest.mark.slow
def test_the_clean_world_at_mu_04_seed_202_names_partial_slip() -> None:
    """The other seed of the mu 0.4 clean-world case (the default run holds seed 101, `quick_cases`): never
    stiffening alone, and
    with the rig's pads profiled per episode (physics/diagnose/pads.py) partial slip is named, alone (before
    them: ambiguous with stiffening, the replay's pads leaving one global mu unable to hold out)."""
    o = _check(S.world("mixed", [("partial-slip", {"mu": 0.4})], 202))
    assert o.verdict == "correct" and o.accepted == ["partial-slip"], o


def _slow(case: S.Case) -> object:
    marks = [pytest.mark.xfail(reason=KNOWN[case.id], strict=True)] if case.id in KNOWN else []
    return pytest.param(case, id=case.id, marks=marks)


@pytest.mark.slow
@pytest.mark.parametrize("case", [_slow(c) for c in S.full_cases() if c not in S.quick_cases()])
def test_sweep_never_names_a_wrong_effect(case: S.Case) -> None:
    _check(case)
