"""The planted-effect sweep (issue 14 item 5): never a confident wrong name.

Every library effect alone at 1.5x, 3x and 10x the noise, seeds 0-2, two smooth-load look-alikes, and all
pairs of library effects at once (tests/diagnose/sweep.py builds the worlds and classifies the outcomes).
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
    if case.kind == "single" and case.strength >= S.DETECT_FROM:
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


def _slow(case: S.Case) -> object:
    marks = [pytest.mark.xfail(reason=KNOWN[case.id], strict=True)] if case.id in KNOWN else []
    return pytest.param(case, id=case.id, marks=marks)


@pytest.mark.slow
@pytest.mark.parametrize("case", [_slow(c) for c in S.full_cases() if c not in S.quick_cases()])
def test_sweep_never_names_a_wrong_effect(case: S.Case) -> None:
    _check(case)
