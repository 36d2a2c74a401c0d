"""The loop's decisions (learning/loop_plan.py): the next step from the diagnosis alone, the stop rule, the keep
rule of a near-miss trial."""

from __future__ import annotations

from learning.loop_plan import Diagnosis, Score, Step, Workspace, keep_near_miss, next_step

REST = {"train.tactile_reference": "rest"}


def test_the_next_step_is_every_accepted_effect_not_on_and_every_remedy_not_applied() -> None:
    diag = Diagnosis(("gain", "viscoelastic"), REST, ("coupling",))
    ws = Workspace(("gain",), {"train.tactile_reference": "absolute"})
    step = next_step(diag, ws, taken=0, max_steps=4, try_near_misses=True)
    assert step == Step("changes", ("viscoelastic",), REST)
    assert step.name(1) == "1-viscoelastic+tactile_reference"
    assert step.note() == "diagnose's: effects add viscoelastic; train.tactile_reference=rest"


def test_nothing_new_stops_or_tries_the_best_untried_near_miss() -> None:
    diag = Diagnosis(("gain",), REST, ("coupling", "dilation"))
    ws = Workspace(("gain",), {"train.tactile_reference": "rest"})
    assert next_step(diag, ws, 0, 4, try_near_misses=False) == "nothing new"
    step = next_step(diag, ws, 0, 4, try_near_misses=True)
    assert step == Step("near-miss", ("coupling",)) and step.name(2) == "2-try-coupling"
    tried = Workspace(ws.effects, ws.values, tried=frozenset({"coupling"}))
    assert next_step(diag, tried, 1, 4, True) == Step("near-miss", ("dilation",))
    assert next_step(diag, Workspace(ws.effects, ws.values, tried=frozenset({"coupling", "dilation"})), 2, 4, True) == (
        "nothing new"
    )


def test_the_step_limit_stops_before_anything_new() -> None:
    diag = Diagnosis(("gain",), {}, ())
    assert next_step(diag, Workspace((), {}), taken=2, max_steps=2, try_near_misses=True) == "step limit"
    assert next_step(diag, Workspace((), {}), taken=0, max_steps=0, try_near_misses=True) == "step limit"


def test_a_remedy_applied_once_is_not_new_when_resized() -> None:
    """The next diagnosis may size a remedy a little differently: applied once, it does not make another step."""
    diag = Diagnosis((), {"train.geometry.rotation_deg": 1.02}, ())
    ws = Workspace((), {"train.geometry.rotation_deg": 1.0})
    assert next_step(diag, ws, 0, 4, False) == Step("changes", (), {"train.geometry.rotation_deg": 1.02})
    done = Workspace((), ws.values, remedied=frozenset({"train.geometry.rotation_deg"}))
    assert next_step(diag, done, 1, 4, False) == "nothing new"


def test_a_near_miss_is_kept_only_when_the_error_falls_and_the_contact_field_improves() -> None:
    before = Score(100e-6, 0.30, 0.60)
    kept, why = keep_near_miss(before, Score(90e-6, 0.35, 0.60))
    assert kept and "100.0 → 90.0 µm" in why and "sim-only F1 0.300 → 0.350" in why
    assert not keep_near_miss(before, Score(110e-6, 0.35, 0.62))[0]  # the markers worse
    assert not keep_near_miss(before, Score(90e-6, 0.30, 0.62))[0]  # sim-only does not rise
    assert not keep_near_miss(before, Score(90e-6, 0.35, 0.55))[0]  # aligned falls
    kept, why = keep_near_miss(before, Score(90e-6, None, None))
    assert not kept and "no real-scraper F1" in why
