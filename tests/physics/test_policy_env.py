"""The closed-loop scraping task: metrics on scripted trajectories with known answers, the expert, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from physics.policy_env.scrape import ScrapeConfig, draw_trial, run_trial, scripted_policy, table_plan
from physics.policy_env.sensing import RigView
from physics.scene import SceneConfig
from tests.physics.test_scene import make_tool

CFG = SceneConfig(solver_iterations=10)
TASK = ScrapeConfig()
SHORT = dataclasses.replace(TASK, steps=22)  # enough for the scripted answers and the determinism check
VIEW = RigView(table_height_error=0.002, tool_point_noise=5e-4)


def _trial(pick: str, seed: int, table_z: float = 0.05):
    tool = make_tool("scraper", pick)
    return tool, draw_trial(tool, 0, table_z, np.random.default_rng(seed), CFG, TASK, VIEW, tool.points)


@pytest.fixture(scope="module")
def expert_runs():
    # the range's ends and middle: the start is fixed in the world, so the expert descends 1 to 11 cm
    return [
        run_trial(*_trial(pick, seed, z), CFG, TASK, VIEW)
        for pick, seed, z in (("lo", 0, 0.0), ("mid", 1, 0.05), ("hi", 2, 0.1))
    ]


def test_the_expert_keeps_contact_and_clears_debris(expert_runs):
    for out in expert_runs:
        assert out.success and out.reached and not out.slipped
        assert out.contact_share >= TASK.contact_share
        assert out.eff > 0.0
        # it regulates: the table's normal force during the stroke stays near the target, below the slip force
        loaded = out.force_path[out.force_path[:, 2] > TASK.contact_force, 2]
        assert 0.3 * TASK.target_force < np.median(loaded) < 1.5 * TASK.target_force


def test_a_trajectory_that_never_touches_scores_zero():
    tool, trial = _trial("mid", 3)
    out = run_trial(tool, trial, CFG, SHORT, VIEW, scripted_policy(np.tile([0.0, 0.004, 0.0, 0, 0, 0], (30, 1))))
    assert out.reached and not out.success  # the edge crossed the line in the air
    assert out.contact_share == 0.0 and out.eff == 0.0
    assert np.all(out.force_path[:, 2] <= TASK.contact_force)


def test_the_same_actions_fail_on_a_lower_table(expert_runs):
    """The task needs the observation: the middle table's expert actions, replayed blind over a table 2.5 cm lower
    (the next height of the demos), never reach it; over the table they were made for they succeed."""
    tool, low = _trial("mid", 1, 0.025)
    out = run_trial(tool, low, CFG, TASK, VIEW, scripted_policy(expert_runs[1].actions))
    assert not out.success and out.contact_share < 0.5


def test_pressing_past_the_grips_friction_slips_and_fails():
    tool, trial = _trial("mid", 4, 0.1)  # the start 1 cm above the table: the press begins at once
    out = run_trial(tool, trial, CFG, SHORT, VIEW, scripted_policy(np.tile([0.0, 0.0, -0.006, 0, 0, 0], (50, 1))))
    assert out.slipped and not out.success
    assert out.steps < SHORT.steps  # the trial ended at the slip
    assert np.linalg.norm(out.force_path[-1]) > 2.0 * TASK.grip_friction * trial.spec.preload


def test_a_trial_is_deterministic_for_its_seed():
    a = run_trial(*_trial("lo", 5), CFG, SHORT, VIEW)
    b = run_trial(*_trial("lo", 5), CFG, SHORT, VIEW)
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.force_path, b.force_path)
    np.testing.assert_array_equal(a.markers, b.markers)
    assert len(a.markers) == len(a.t) == a.steps * 3 + 1  # every frame reported once, 3 per control step
    assert a.eff == b.eff


def test_the_rig_sees_the_table_with_its_error_and_the_start_is_fixed_in_the_world():
    errors = np.array([t.table_observed - t.table_z for t in (_trial("mid", s)[1] for s in range(40))])
    assert 0.001 < errors.std() < 0.003  # VIEW's 2 mm
    # the edge starts at start_height whatever the table: the clearance to find is the table's
    for z in (0.0, 0.1):
        trial = _trial("mid", 7, z)[1]
        assert trial.table_z == z and trial.spec.approach_height == pytest.approx(TASK.start_height - z)
    with pytest.raises(ValueError, match="below the start height"):
        _trial("mid", 7, TASK.start_height - 0.001)


def test_params_keep_every_table_below_the_start():
    from pydantic import ValidationError

    from schemas.params.policy import PolicyParams

    PolicyParams()  # the defaults: tables up to 10 cm under an 11 cm start
    with pytest.raises(ValidationError, match="below policy.scrape.start_height"):
        PolicyParams.model_validate({"scrape": {"start_height": 0.09}})


def test_table_plans_cover_the_heights_evenly_in_a_drawn_order():
    heights = (0.0, 0.025, 0.05, 0.075, 0.1)
    plan = table_plan(heights, 12, np.random.default_rng(0))
    values, counts = np.unique(plan, return_counts=True)
    np.testing.assert_array_equal(values, heights)
    assert set(counts) == {2, 3} and counts.sum() == 12  # each as often as 12 allows
    np.testing.assert_array_equal(plan, table_plan(heights, 12, np.random.default_rng(0)))
    assert not np.array_equal(plan, np.sort(plan))  # drawn, not in the given order
