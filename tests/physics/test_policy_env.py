"""The closed-loop scraping task: metrics on scripted trajectories with known answers, the expert, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from physics.policy_env.scrape import ScrapeConfig, draw_trial, eff_norm, run_trial, scripted_policy
from physics.policy_env.sensing import RigView
from physics.scene import SceneConfig
from tests.physics.test_scene import make_tool

CFG = SceneConfig(solver_iterations=20)
TASK = ScrapeConfig()
SHORT = dataclasses.replace(TASK, steps=22)  # enough for the scripted answers and the determinism check
VIEW = RigView(table_height_error=0.002, tool_point_noise=5e-4)


def _trial(pick: str, seed: int, heights: tuple[float, ...] = (0.0, 0.02, 0.04)):
    tool = make_tool("scraper", pick)
    return tool, draw_trial(tool, 0, heights, np.random.default_rng(seed), CFG, TASK, VIEW, tool.points)


@pytest.fixture(scope="module")
def expert_runs():
    return [run_trial(*_trial(pick, seed), CFG, TASK, VIEW) for pick, seed in (("lo", 0), ("mid", 1), ("hi", 2))]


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


def test_pressing_past_the_grips_friction_slips_and_fails():
    tool, trial = _trial("mid", 4)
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


def test_the_rig_sees_the_table_with_its_error_and_the_trial_draws_the_height():
    heights = {(_trial("mid", s)[1].table_z) for s in range(12)}
    assert heights == {0.0, 0.02, 0.04}
    errors = np.array([t.table_observed - t.table_z for t in (_trial("mid", s)[1] for s in range(40))])
    assert 0.001 < errors.std() < 0.003  # VIEW's 2 mm


def test_eff_norm_is_the_papers():
    np.testing.assert_allclose(eff_norm(np.array([0.5, 0.5, 0.9]), np.array([0.09, 0.045, 0.03])),
                               [0.5, 1.0, 1.0])
    # against the longest blade of every tool evaluated, not only of these trials
    np.testing.assert_allclose(eff_norm(np.array([0.2, 0.2]), np.array([0.045, 0.03]), 0.09), [0.4, 0.6])
    assert dataclasses.asdict(TASK)["line"] > TASK.debris_ahead + TASK.row_spacing  # the debris start short of it


def test_the_debris_lane_is_centred_on_the_blade():
    tool, trial = _trial("lo", 6)  # the narrowest blade (4 cm): only the middle column lies in its path
    x = trial.debris.centres[:, 0]
    middle = np.median(x)
    assert np.sum(np.abs(x - middle) < 0.002) == TASK.debris_rows
    # the middle column sits within a millimetre of the blade's centre line (the tool's x at the start)
    assert abs(middle - trial.spec.centre_xy[0]) < 0.0015
