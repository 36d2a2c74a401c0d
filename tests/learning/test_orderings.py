"""The paper's orderings as paired bootstrap tests (learning/orderings.py): verdicts on constructed scores."""

from __future__ import annotations

import numpy as np
import pytest

from learning.evaluation import frame_scores
from learning.orderings import LOWER_IS_BETTER, ORDERINGS, PAPER_TABLES, Ordering, against_each, judge_ordering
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
    "mid_force": _model(0.05, 0.8, 7),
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
    assert _test("good", "good2", ">=")["verdict"] == "holds" and _test("good2", "good", ">=")["verdict"] == "holds"
    # neither direction holds: both one-sided p's well above alpha, not merely one of them
    there, back = _test("good", "good2"), _test("good2", "good")
    assert there["verdict"] == "fails" and back["verdict"] == "fails"
    assert 0.05 < there["p"] < 0.95 and 0.05 < back["p"] < 0.95


def test_the_same_frames_separate_a_planted_difference() -> None:
    """The neither-way pair above is not a test that cannot hold: on the same truth, frames and draws, a model
    with fewer flips than `good2` holds over it, and not the reverse."""
    sharper = {**SCORES, "sharper": _model(0.0, 0.3, 3)}
    o, rev = (Ordering("k", "claim", "sim", "f1", a, b, ">") for a, b in (("sharper", "good2"), ("good2", "sharper")))
    rng = np.random.default_rng
    assert judge_ordering(o, sharper, EPISODE, 400, rng(5))["verdict"] == "holds"
    assert judge_ordering(rev, sharper, EPISODE, 400, rng(5))["verdict"] == "fails"


def test_non_inferiority_fails_for_a_clearly_worse_model() -> None:
    assert _test("good", "bad", ">=")["verdict"] == "holds"
    r = _test("bad", "good", ">=")
    assert r["verdict"] == "fails" and r["effect_lo"] < -0.05
    r = _test("bad", "good", ">=", "force_nmse")
    assert r["verdict"] == "fails" and r["effect_hi"] < 0


def _judge_all(orderings: tuple[Ordering, ...], variant: str) -> dict[str, str]:
    """Each member's verdict by the variant it compares `variant` with."""
    rng = np.random.default_rng
    return {
        (o.worse if o.better == variant else o.better): judge_ordering(o, SCORES, EPISODE, 400, rng(5))["verdict"]
        for o in orderings
    }


def test_the_lowest_error_is_one_ordering_per_other_variant() -> None:
    others = {"bad": "T9 1 vs 2", "mid_force": "T9 1 vs 1.5"}
    lowest = against_each("x_lowest", "good's error the lowest", "sim", "force_nmse", "good", others)
    assert [o.key for o in lowest] == ["x_lowest_vs_bad", "x_lowest_vs_mid_force"]
    assert [o.claim for o in lowest] == [
        "good's error the lowest (against bad)",
        "good's error the lowest (against mid_force)",
    ]
    assert all(o.better == "good" and o.strength == ">" for o in lowest) and lowest[1].paper == "T9 1 vs 1.5"
    assert _judge_all(lowest, "good") == {"bad": "holds", "mid_force": "holds"}
    # a variant that is not the lowest: the member against the one below it fails, the other still holds
    mid = against_each("m", "mid's error the lowest", "sim", "force_nmse", "mid_force", {"good": "", "bad": ""})
    assert _judge_all(mid, "mid_force") == {"good": "fails", "bad": "holds"}
    # the worst, read the other way round: each other variant better than it
    worst = against_each("w", "bad the worst", "sim", "f1", "bad", {"good": "", "good2": ""}, best=False)
    assert all(o.worse == "bad" for o in worst) and _judge_all(worst, "bad") == {"good": "holds", "good2": "holds"}
    assert _judge_all(against_each("w", "good the worst", "sim", "f1", "good", {"bad": ""}, best=False), "good") == {
        "bad": "fails"
    }
    # a member's strength and key can be its own
    s = against_each(
        "s", "c", "sim", "f1", "good", {"good2": "", "bad": ""}, strength={"good2": ">="}, keys={"bad": "k"}
    )
    assert [(o.key, o.strength) for o in s] == [("s_vs_good2", ">="), ("k", ">")]
    assert _judge_all(s, "good") == {"good2": "holds", "bad": "holds"}


def test_twice_is_required_for_much_better() -> None:
    mid = {**SCORES, "mid": _model(0.12, 0.3, 6)}
    o = Ordering("k", "claim", "sim", "f1", "good", "mid", ">>")
    r = judge_ordering(o, mid, EPISODE, 400, np.random.default_rng(5))
    assert r["p"] < 0.05 and r["ratio"] < 2 and r["verdict"] == "fails"


def test_no_probability_head_is_not_applicable() -> None:
    assert _test("headless", "bad")["verdict"] == "n/a"
    assert _test("good", "missing")["verdict"] == "n/a"


def test_the_paper_orderings_are_well_formed_and_tabulate() -> None:
    from learning.variants import VARIANTS

    assert len({o.key for o in ORDERINGS}) == len(ORDERINGS) and all(o.paper for o in ORDERINGS)
    assert all(o.better in VARIANTS and o.worse in VARIANTS for o in ORDERINGS)
    lines = orderings_table([_test("good", "bad", ">>"), _test("headless", "bad")], 400)
    assert any("| holds |" in line for line in lines) and any("n/a | n/a |" in line for line in lines)


def test_the_orderings_are_the_paper_claims_in_its_form() -> None:
    form = {o.key: (o.better, o.worse, o.strength) for o in ORDERINGS}
    # a collapse only where the paper says sim-only fails almost completely; superiority where it claims it
    assert {k for k, (*_, s) in form.items() if s == ">>"} == {
        "aligned_vs_sim_only_scraper",
        "aligned_vs_sim_only_crayon",
    }
    assert form["cloud_vs_2d_sim"] == ("aligned", "tactile-2d", ">")  # 0.587 vs 0.531, p < 0.001: not a margin
    for key, pair in {
        "aligned_vs_real_only_scraper": ("aligned", "real-only"),
        "aligned_vs_no_tactile_scraper": ("aligned", "no-tactile"),
        "aligned_vs_no_tactile_crayon": ("aligned", "no-tactile"),
        "ours_vs_no_tactile_sim": ("aligned", "no-tactile"),
    }.items():
        assert form[key] == (*pair, ">")
    lowest = {o.worse: o.strength for o in ORDERINGS if o.claim.startswith("aligned's real-crayon force error")}
    assert lowest == {"sim-only": ">", "real-only": ">", "no-tactile": ">", "no-prob": ">="}  # "changes little"
    real_only = {o.worse for o in ORDERINGS if o.claim.startswith("real-only's real-scraper force error the lowest")}
    assert real_only == set(PAPER_TABLES["real_scraper"]) - {"real-only"}
    # every claimed direction is the paper's own numbers' (on sim its model is the sim-only row)
    for o in ORDERINGS:
        table = PAPER_TABLES[o.split]
        b, w = (table.get("sim-only" if o.split == "sim" and v == "aligned" else v) for v in (o.better, o.worse))
        vals = [getattr(c, "force_mse" if o.metric in LOWER_IS_BETTER else o.metric) for c in (b, w) if c]
        if o.strength == ">=" or len(vals) < 2 or None in vals:
            continue
        good, bad = vals if o.metric not in LOWER_IS_BETTER else vals[::-1]
        assert good >= bad, o.key


# --- over training seeds as well as episodes: one FrameScores per seed, the same frames in the same order


def _seeds(o: Ordering, runs: dict, seeds: dict | None = None) -> dict:
    return judge_ordering(o, runs, EPISODE, 400, np.random.default_rng(5), seeds=seeds)


def _f1(better: str, worse: str) -> Ordering:
    return Ordering("k", "claim", "sim", "f1", better, worse, ">")


def test_one_run_in_a_list_is_the_single_run() -> None:
    o = _f1("good", "bad")
    single = judge_ordering(o, SCORES, EPISODE, 400, np.random.default_rng(5))
    listed = _seeds(o, {"good": [SCORES["good"]], "bad": (SCORES["bad"],)})
    assert listed == single and single["runs"] == 1


def test_a_direction_on_every_seed_holds_over_seeds_and_its_reverse_fails() -> None:
    runs = {"a": [_model(0.05, 0.3, 10 + s) for s in range(4)], "b": [_model(0.3, 0.3, 20 + s) for s in range(4)]}
    r = _seeds(_f1("a", "b"), runs)
    assert r["verdict"] == "holds" and r["runs"] == 4 and r["effect_lo"] > 0 and r["p"] < 0.01
    assert _seeds(_f1("b", "a"), runs)["verdict"] == "fails"


def test_an_effect_of_one_seed_that_flips_on_others_fails_over_seeds() -> None:
    """Seed 0 alone holds a clear difference; over four seeds (two good, two poor runs of `a`) the mean effect is
    small against the seeds' spread, so the seed resampling puts it in doubt."""
    runs = {
        "a": [_model(f, 0.3, 30 + s) for s, f in enumerate((0.05, 0.25, 0.25, 0.05))],
        "b": [_model(0.15, 0.3, 40 + s) for s in range(4)],
    }
    o = _f1("a", "b")
    assert _seeds(o, {k: v[:1] for k, v in runs.items()})["verdict"] == "holds"
    r = _seeds(o, runs)
    assert r["effect"] > 0 and r["verdict"] == "fails" and r["p"] > 0.1 and r["effect_lo"] < 0


def test_pairing_by_seed_narrows_the_interval_when_seeds_are_correlated() -> None:
    """A seed's quality moves both variants (b a little worse at every seed): paired by seed the difference is
    that little; with other seed lists the two sides are drawn apart and the seeds' spread enters twice."""
    quality = (0.05, 0.3, 0.1, 0.25)
    runs = {
        "a": [_model(q, 0.3, 50 + s) for s, q in enumerate(quality)],
        "b": [_model(q + 0.04, 0.3, 60 + s) for s, q in enumerate(quality)],
    }
    o = _f1("a", "b")
    paired = _seeds(o, runs)
    unpaired = _seeds(o, runs, seeds={"a": [0, 1, 2, 3], "b": [10, 11, 12, 13]})
    assert paired["effect"] == pytest.approx(unpaired["effect"])
    width = {k: r["effect_hi"] - r["effect_lo"] for k, r in (("paired", paired), ("unpaired", unpaired))}
    assert width["paired"] < 0.5 * width["unpaired"]
    assert paired["verdict"] == "holds" and unpaired["verdict"] == "fails"


def test_runs_on_other_frames_are_refused() -> None:
    short = frame_scores(TRUTH[:30], TRUTH[:30], FORCE[:30], FORCE[:30])
    with pytest.raises(ValueError, match="frames"):
        _seeds(_f1("good", "bad"), {"good": [SCORES["good"], short], "bad": [SCORES["bad"]] * 2})
