"""The paper's orderings as paired bootstrap tests (learning/orderings.py): verdicts on constructed scores."""

from __future__ import annotations

import numpy as np
import pytest

from learning.evaluation import frame_scores
from learning.orderings import ORDERINGS, Ordering, judge_ordering
from report.tables import orderings_table

RNG = np.random.default_rng(0)
FRAMES, POINTS = 60, 40
EPISODE = np.repeat(np.arange(12), FRAMES // 12)
TRUTH = (RNG.random((FRAMES, POINTS)) < 0.2).astype(float)
FORCE = RNG.normal(size=(FRAMES, POINTS, 3)) * TRUTH[..., None]


def _model(flip: float, force_noise: float, seed: int, use_prob: bool = True):
    rng = np.random.default_rng(seed)
    wrong = rng.random(TRUTH.shape) < flip
    prob = np.where(wrong, 1.0 - TRUTH, TRUTH)
    force = FORCE + force_noise * rng.normal(size=FORCE.shape)
    return frame_scores(prob if use_prob else None, TRUTH, force, FORCE)


SCORES = {
    "good": _model(0.05, 0.3, 1),
    "bad": _model(0.45, 1.5, 2),
    "good2": _model(0.05, 0.3, 3),
    "headless": _model(0.0, 0.3, 4, use_prob=False),
}


def _test(better: str, worse: str, strength: str = ">", metric: str = "f1") -> dict:
    o = Ordering("k", "claim", "sim", metric, better, worse, strength)
    return judge_ordering(o, SCORES, EPISODE, 400, np.random.default_rng(5))


def test_a_clear_difference_holds_and_its_reverse_fails() -> None:
    r = _test("good", "bad", ">>")
    assert r["verdict"] == "holds" and r["effect"] > 0.3 and r["effect_lo"] > 0 and r["p"] == 0.0 and r["ratio"] >= 2
    rev = _test("bad", "good")
    assert rev["verdict"] == "fails" and rev["effect"] < 0 and rev["p"] == 1.0
    assert rev["effect"] == pytest.approx(-r["effect"])


def test_an_error_metric_is_better_when_lower() -> None:
    r = _test("good", "bad", ">", "force_nmse")
    assert (
        r["verdict"] == "holds"
        and r["effect"] == pytest.approx(r["worse_value"] - r["better_value"])
        and r["effect"] > 0
    )


def test_equal_models_are_non_inferior_but_not_better() -> None:
    assert _test("good", "good2", ">=")["verdict"] == "holds"
    # neither direction: one of the two would fail whatever the scores (their one-sided p's sum to at least 1)
    assert _test("good", "good2", ">")["verdict"] == "fails" and _test("good2", "good", ">")["verdict"] == "fails"


def test_twice_is_required_for_much_better() -> None:
    mid = {**SCORES, "mid": _model(0.12, 0.3, 6)}
    o = Ordering("k", "claim", "sim", "f1", "good", "mid", ">>")
    r = judge_ordering(o, mid, EPISODE, 400, np.random.default_rng(5))
    assert r["p"] < 0.05 and r["ratio"] < 2 and r["verdict"] == "fails"


def test_no_probability_head_is_not_applicable() -> None:
    assert _test("headless", "bad")["verdict"] == "n/a"
    assert _test("good", "missing")["verdict"] == "n/a"


def test_the_seed_orderings_are_well_formed_and_tabulate() -> None:
    from learning.variants import VARIANTS

    assert len({o.key for o in ORDERINGS}) == len(ORDERINGS)
    assert all(o.better in VARIANTS and o.worse in VARIANTS for o in ORDERINGS)
    lines = orderings_table([_test("good", "bad", ">>"), _test("headless", "bad")], 400)
    assert any("| holds |" in line for line in lines) and any("n/a | n/a |" in line for line in lines)
