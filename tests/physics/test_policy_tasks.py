"""The closed-loop drawing and peeling tasks: their metrics on scripted trajectories with known answers, the
experts, determinism, and the demos artifact of neither (the default config's)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from physics.policy_env import draw, peel
from physics.policy_env.scrape import scripted_policy
from physics.policy_env.sensing import RigView
from physics.scene import SceneConfig
from tests.physics.test_scene import make_tool

CFG = SceneConfig(solver_iterations=10)
VIEW = RigView(table_height_error=0.002, tool_point_noise=5e-4)
DRAW, PEEL = draw.DrawConfig(), peel.PeelConfig()
STILL = np.zeros((200, 6))


def _draw_trial(pick: str, seed: int, table_z: float):
    tool = make_tool("crayon", pick)
    return tool, draw.draw_trial(tool, 0, table_z, np.random.default_rng(seed), CFG, DRAW, VIEW, tool.points)


def _peel_trial(pick: str, seed: int, table_z: float):
    tool = make_tool("peeler", pick)
    return tool, peel.draw_trial(tool, 0, table_z, np.random.default_rng(seed), CFG, PEEL, VIEW, tool.points)


# ---------------------------------------------------------------------------------------------- draw
def test_consistency_counts_the_path_traced_in_the_band():
    cross = draw.cross_of(np.zeros(2), 0.03)
    path = draw.cross_path(cross, DRAW.path_spacing)
    assert len(path) == 2 * 31  # both ends of each 3 cm arm at 1 mm
    tip = np.column_stack([path, np.zeros(len(path))])
    inside = np.full(len(path), 1.0)
    assert draw.consistency(tip, inside, cross, DRAW) == 1.0
    assert draw.consistency(tip, np.zeros(len(path)), cross, DRAW) == 0.0  # in the air: no trace
    assert draw.consistency(tip, np.full(len(path), DRAW.band_high + 0.1), cross, DRAW) == 0.0  # too hard
    # the first arm only, in band: its 31 points and the 5 of the second within the 2 mm trace of the crossing
    first = np.arange(len(path)) < 31
    assert draw.consistency(tip, np.where(first, 1.0, 0.0), cross, DRAW) == pytest.approx(36 / 62)
    # the first arm drawn 3 mm to its side traces none of it (the trace radius is 2 mm), only the 5 points of the
    # second arm it crosses within 2 mm
    beside = tip[:31] + np.array([0.003, 0.0, 0.0])
    assert draw.consistency(beside, np.ones(31), cross, DRAW) == pytest.approx(5 / 62)


@pytest.fixture(scope="module")
def draw_runs():
    # the range's ends and middle: the start is fixed in the world, so the expert descends 1 to 11 cm
    return [
        draw.run_trial(*_draw_trial(p, s, z), CFG, DRAW, VIEW)
        for p, s, z in (("lo", 0, 0.0), ("mid", 1, 0.05), ("hi", 2, 0.1))
    ]


def test_the_draw_expert_traces_the_cross_in_the_band(draw_runs):
    for out in draw_runs:
        assert out.success and not out.snapped and not out.slipped
        assert out.consistency >= DRAW.success_consistency
        loaded = out.force_path[out.force_path[:, 2] > DRAW.contact_force, 2]
        assert DRAW.band_low < np.median(loaded) < DRAW.band_high and loaded.max() < DRAW.break_force
        assert np.abs(out.actions[:, 5]).sum() == pytest.approx(0.5 * np.pi)  # the quarter turn between the arms


def test_a_drawing_that_never_touches_scores_zero():
    tool, trial = _draw_trial("mid", 3, 0.0)
    # the cross's motion 5 cm above the surface
    moves = np.concatenate(
        [np.tile([0.0, -0.003, 0.0, 0, 0, 0], (10, 1)), np.tile([0.003, 0.0, 0.0, 0, 0, 0], (10, 1))]
    )
    out = draw.run_trial(tool, trial, CFG, dataclasses.replace(DRAW, steps=20), VIEW, scripted_policy(moves))
    assert out.consistency == 0.0 and not out.success and not out.snapped
    assert np.all(out.force_path[:, 2] <= DRAW.contact_force)


def test_pressing_through_the_break_force_snaps_and_ends_the_trial():
    tool, trial = _draw_trial("mid", 4, 0.1)  # the tip 1 cm above the surface: the press begins at once
    out = draw.run_trial(tool, trial, CFG, DRAW, VIEW, scripted_policy(np.tile([0.0, 0.0, -0.004, 0, 0, 0], (50, 1))))
    assert out.snapped and not out.slipped and not out.success
    assert out.steps < DRAW.steps  # it ended at the snap
    assert out.force_path[:, 2].max() > DRAW.break_force
    assert out.force_path[:, 2].max() < 2.0 * DRAW.grip_friction * trial.spec.preload  # before the grasp slips


def test_the_draw_experts_actions_replayed_over_a_lower_surface_do_not_draw(draw_runs):
    """The task needs the observation: the middle surface's expert actions over a surface 5 cm lower trace
    nothing."""
    tool, low = _draw_trial("mid", 1, 0.0)
    out = draw.run_trial(tool, low, CFG, DRAW, VIEW, scripted_policy(draw_runs[1].actions))
    assert out.consistency == 0.0 and not out.success


def test_a_draw_trial_is_deterministic_for_its_seed():
    short = dataclasses.replace(DRAW, steps=24)
    a = draw.run_trial(*_draw_trial("lo", 5, 0.09), CFG, short, VIEW)
    b = draw.run_trial(*_draw_trial("lo", 5, 0.09), CFG, short, VIEW)
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.force_path, b.force_path)
    np.testing.assert_array_equal(a.markers, b.markers)
    assert a.consistency == b.consistency and len(a.t) == a.steps * 3 + 1


# ---------------------------------------------------------------------------------------------- peel
def _carrot() -> peel.Carrot:
    return peel.Carrot(np.zeros(2), np.array([0.0, 1.0]), 0.16, 0.015, 0.6, 0.02)


def test_the_carrot_lies_on_the_table_and_tapers():
    c = _carrot()
    v = c.vertices()
    assert v[:, 2].min() == pytest.approx(0.02)  # resting on the table
    assert c.top(0.0) == pytest.approx(0.02 + 0.03) and c.top(0.16) == pytest.approx(0.02 + 0.018)
    assert np.all(np.diff(c.top(np.linspace(0, 0.16, 9))) < 0)  # the top falls to the thin end
    assert c.along(np.array([0.3, 0.05, 1.0])) == pytest.approx(0.05) and c.across(
        np.array([0.01, 0.05])
    ) == pytest.approx(0.01)
    seen = c.upper_surface()
    assert seen.shape == (peel.SCAN_RINGS * peel.SCAN_AROUND, 3) and np.all(
        seen[:, 2] >= 0.02 + c.radius_at(0.16) - 1e-9
    )


def test_peel_metrics_of_a_scripted_stroke_with_a_known_loaded_length():
    c, hz = _carrot(), 30.0
    s = np.linspace(0.0, 0.09, 91)  # 1 mm a frame along the axis
    blade = np.column_stack([np.zeros_like(s), s, c.top(s)])
    load = np.where((s >= 0.02) & (s <= 0.07), 1.5, 0.0)  # loaded over 5 cm, 51 frames (1.67 s)
    contact, cut_in, length = peel.peel_metrics(blade, load, c, PEEL, hz)
    assert contact and cut_in and length == pytest.approx(0.05)
    # touched but never loaded: contact without a cut
    assert peel.peel_metrics(blade, np.where(load > 0, 0.2, 0.0), c, PEEL, hz) == (True, False, 0.0)
    # loaded in bursts shorter than cut_in_time: no cut-in, the loaded pairs' length still counts
    bursts = np.where((np.arange(len(s)) % 10 < 5) & (load > 0), 1.5, 0.0)
    contact, cut_in, length = peel.peel_metrics(blade, bursts, c, PEEL, hz)
    assert contact and not cut_in and length == pytest.approx(0.02, abs=0.0015)
    assert peel.peel_metrics(blade, np.zeros_like(s), c, PEEL, hz) == (False, False, 0.0)


@pytest.fixture(scope="module")
def peel_runs():
    return [peel.run_trial(*_peel_trial(p, s, z), CFG, PEEL, VIEW) for p, s, z in (("lo", 0, 0.0), ("hi", 2, 0.1))]


def test_the_peel_expert_cuts_in_along_the_carrot(peel_runs):
    for out in peel_runs:
        assert out.success and out.contact and out.cut_in and not out.slipped
        assert out.peel_length >= PEEL.success_share * PEEL.stroke
        loaded = out.force_path[out.force_path[:, 2] > PEEL.load_force, 2]
        assert 0.5 * PEEL.target_force < np.median(loaded) < 1.5 * PEEL.target_force


def test_a_stroke_above_the_carrot_scores_zero():
    tool, trial = _peel_trial("mid", 3, 0.0)
    out = peel.run_trial(
        tool,
        trial,
        CFG,
        dataclasses.replace(PEEL, steps=25),
        VIEW,
        scripted_policy(np.tile([0, 0.003, 0, 0, 0, 0], (25, 1))),
    )
    assert not out.contact and not out.cut_in and out.peel_length == 0.0 and not out.success


def test_a_peel_trial_is_deterministic_for_its_seed():
    short = dataclasses.replace(PEEL, steps=30)
    a = peel.run_trial(*_peel_trial("mid", 5, 0.09), CFG, short, VIEW)
    b = peel.run_trial(*_peel_trial("mid", 5, 0.09), CFG, short, VIEW)
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.force_path, b.force_path)
    np.testing.assert_array_equal(a.markers, b.markers)
    assert a.peel_length == b.peel_length


def test_the_carrot_is_drawn_within_its_ranges_and_the_rig_scans_it():
    trials = [_peel_trial("mid", s, 0.05)[1] for s in range(12)]
    radii = np.array([t.carrot.radius for t in trials])
    assert np.all((radii >= PEEL.carrot_radius[0]) & (radii <= PEEL.carrot_radius[1])) and radii.std() > 0
    for t in trials:
        assert abs(t.carrot.axis[0]) <= np.sin(PEEL.yaw_jitter) + 1e-12
        # the blade starts over the stroke's start, start_along from the thick end, within offset_jitter of the axis
        blade = t.spec.centre_xy
        assert t.carrot.along(np.array(blade)) == pytest.approx(PEEL.start_along, abs=2e-3)
        assert abs(t.carrot.across(np.array(blade))) <= PEEL.offset_jitter + 2e-3
        noise = t.carrot_points - t.carrot.upper_surface()
        assert 0 < noise.std() < 1e-3


# ---------------------------------------------------------------------------------------------- the artifact
def test_task_demos_of_no_task_is_an_empty_artifact(tmp_path: Path):
    """The default config lists scraping only: the demos stage still writes task_demos.zarr, with no demo."""
    from pipeline.store import open_artifact
    from pipeline.store.writing import ArtifactWriter
    from schemas.params.policy import PolicyParams
    from schemas.policy import TASK_DEMOS
    from stages.demos import write_task_demos

    w = ArtifactWriter(tmp_path / "task_demos.zarr", TASK_DEMOS)
    write_task_demos(w, [], "default", CFG, PolicyParams())
    w.finalize({})
    art = open_artifact(tmp_path / "task_demos.zarr", TASK_DEMOS)
    assert len(art.numpy("task")) == 0 and art.numpy("markers").shape == (0, 2, 63, 3) and art.attrs["tasks"] == []
