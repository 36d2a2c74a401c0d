"""Strokes that lift and hover, and the oracle that labels contact only where the tool touches.

A hovering frame is what a rig's geometry cannot tell from a light touch: the tool within a few millimetres of
the table. The paper's real labels gate such frames out by the tactile signal; the world's oracle gates them by
the truth (the environment's load on the tool), so a hovering frame is labelled no contact however close.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydantic import ValidationError

from physics.force_labels import TOUCH_LOAD, EpisodeContacts
from physics.labels import EpisodeGeometry, contact_probability, episode_sdf
from physics.scene import SceneConfig, plan_trajectories, with_hover
from physics.simulation import simulate_episode
from physics.tasks import APPROACH_S, HOLD_S, LIFT_S, PRESS_S, tool_trajectory
from physics.world import oracle_labels
from schemas.world import WorldEpisodes
from tests.physics.test_scene import TABLE, make_tool, spec_for

BOX = np.array([[x, y, z] for x in (-0.01, 0.01) for y in (-0.02, 0.02) for z in (-0.05, 0.0)])
ARGS = dict(
    hull_vertices=BOX,
    surface_z=0.0,
    centre_xy=np.zeros(2),
    heading=0.0,
    tilt=0.0,
    stroke_angle=0.0,
    stroke_length=0.06,
    stroke_speed=0.03,
    press_depth=0.003,
    approach_height=0.02,
    lift_height=0.03,
)


def _clearance(traj, t: float) -> float:
    """The box's lowest vertex above the surface at time t (the script's own clearance)."""
    pos, _, rot, _ = traj.evaluate(np.array([t]))
    return float((BOX @ rot[0].T + pos[0])[:, 2].min())


def test_a_hovering_stroke_glides_at_its_clearance_and_presses_only_in_its_middle_third():
    hover = 0.004
    traj = tool_trajectory("scrape", **ARGS, hover_height=hover)
    third = ARGS["stroke_length"] / ARGS["stroke_speed"] / 3.0
    glide_in = HOLD_S + APPROACH_S  # the glide over the first third starts here
    assert _clearance(traj, glide_in) == pytest.approx(hover, abs=1e-12)
    assert _clearance(traj, glide_in + third) == pytest.approx(hover, abs=1e-12)
    press_end = glide_in + third + PRESS_S + third
    assert _clearance(traj, glide_in + third + PRESS_S) == pytest.approx(-ARGS["press_depth"], abs=1e-12)
    assert _clearance(traj, press_end) == pytest.approx(-ARGS["press_depth"], abs=1e-12)
    assert _clearance(traj, press_end + PRESS_S + third) == pytest.approx(hover, abs=1e-12)
    # the same start and end as the stroke without hover, one press longer
    plain = tool_trajectory("scrape", **ARGS)
    np.testing.assert_allclose(traj.positions[[0, -1], :2], plain.positions[[0, -1], :2], atol=1e-12)
    assert traj.duration == pytest.approx(plain.duration + PRESS_S)
    assert plain.duration == pytest.approx(2 * HOLD_S + APPROACH_S + PRESS_S + 3 * third + LIFT_S)


def test_hover_zero_is_the_plain_stroke_and_a_negative_hover_is_refused():
    a, b = tool_trajectory("scrape", **ARGS), tool_trajectory("scrape", **ARGS, hover_height=0.0)
    for x, y in zip((a.times, a.positions, a.rotations), (b.times, b.positions, b.rotations), strict=True):
        assert x.tobytes() == y.tobytes()
    with pytest.raises(ValueError, match="hover_height"):
        tool_trajectory("scrape", **ARGS, hover_height=-0.001)


def test_world_hover_range_is_checked():
    assert WorldEpisodes(heights=(0.0,), hover=(0.006, 0.012)).hover == (0.006, 0.012)
    with pytest.raises(ValidationError, match="low <= high"):
        WorldEpisodes(heights=(0.0,), hover=(0.012, 0.006))
    with pytest.raises(ValidationError):
        WorldEpisodes(heights=(0.0,), hover=(0.0, 0.006))


def test_frame_loads_sum_each_frames_contacts_empty_frames_zero():
    c = EpisodeContacts(
        offsets=np.array([0, 0, 2, 2, 3]),
        pos_world=np.zeros((3, 3)),
        normal=np.zeros((3, 3)),
        normal_force=np.array([0.5, 0.25, 2.0]),
    )
    np.testing.assert_array_equal(c.frame_loads(), [0.0, 0.75, 0.0, 2.0])


@pytest.fixture(scope="module")
def hovering_episode():
    tool = make_tool("scraper")
    spec = spec_for(tool, "scrape", stroke_length=0.045, stroke_speed=0.03, press_depth=0.003, tilt=0.7)
    spec = with_hover(spec, tool, 0.006)
    assert spec.duration == pytest.approx(plan_trajectories(tool, spec)[1].duration)
    return tool, simulate_episode(tool, spec, SceneConfig(compensate_tool_weight=True))


def test_the_oracle_labels_hovering_frames_no_contact_and_touching_frames_by_their_gap(hovering_episode):
    tool, rec = hovering_episode
    contacts = EpisodeContacts(rec.contact_offsets, rec.contact_pos_world, rec.contact_normal, rec.contact_normal_force)
    geo = EpisodeGeometry(tool.points, rec.tool_pose, TABLE.to_vector())
    prob, force = oracle_labels((geo, contacts), {}, {})
    sdf = episode_sdf(geo)
    touching = contacts.frame_loads() > TOUCH_LOAD
    gap = sdf.min(axis=1)
    hovering = ~touching & (gap < 0.005)  # within the label's half gap: geometry alone would call it contact
    assert touching.sum() >= 5 and hovering.sum() >= 5, "the stroke both presses and hovers near the table"
    assert np.all(prob[hovering] == 0.0) and np.all(force[hovering] == 0.0)
    assert contact_probability(sdf[hovering]).max() > 0.5  # what the ungated label would have said
    np.testing.assert_array_equal(prob[touching], contact_probability(sdf[touching]))
    assert np.all(prob[touching].max(axis=1) > 0.5)
    # the hovering frames lie on both sides of the press: the tool lifts off and comes back
    idx = np.flatnonzero(touching)
    assert hovering[: idx[0]].any() and hovering[idx[-1] + 1 :].any()


def test_with_hover_keeps_every_other_draw():
    tool = make_tool("scraper")
    spec = spec_for(tool, "scrape")
    hov = with_hover(spec, tool, 0.005)
    assert dataclasses.replace(hov, hover_height=0.0, duration=spec.duration) == spec


def test_touch_gated_labels_keep_the_touching_frames_and_zero_the_rest():
    from physics.force_labels import touch_gated

    c = EpisodeContacts(
        offsets=np.array([0, 0, 1, 3, 4]),
        pos_world=np.zeros((4, 3)),
        normal=np.zeros((4, 3)),
        normal_force=np.array([TOUCH_LOAD / 2, 0.004, 0.007, 0.3]),  # loads 0, 0.005, 0.011, 0.3 N
    )
    prob = np.full((4, 5), 0.8)
    np.testing.assert_array_equal(touch_gated(prob, c), prob * np.array([0, 0, 1, 1])[:, None])
