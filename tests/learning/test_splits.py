"""Episode splits: whole tools held out, and the calibration episodes share no group with the fitted ones."""

from __future__ import annotations

import numpy as np

from learning.splits import calibration_split, sim_splits


def test_sim_test_tools_are_whole_and_disjoint() -> None:
    episode_tool = np.repeat(np.arange(10), 2)
    s = sim_splits(episode_tool, 0.2, np.random.default_rng(0))
    assert len(np.unique(episode_tool[s["test"]])) == 2
    assert not set(episode_tool[s["test"]]) & set(episode_tool[s["train"]])
    assert np.array_equal(np.sort(np.concatenate([s["train"], s["test"]])), np.arange(20))


def test_calibration_holds_out_whole_groups_of_the_training_episodes() -> None:
    train = np.array([0, 1, 2, 3, 6, 7, 8, 9, 10, 11])
    groups = train // 2  # two episodes per tool: five tools
    fit, cal = calibration_split(train, groups, np.random.default_rng(1))
    assert np.array_equal(np.sort(np.concatenate([fit, cal])), train)
    assert len(cal) == 2 and not set(cal // 2) & set(fit // 2)  # one tool of five, both its episodes
    # many groups: a fifth of them; one group: all of it is fitted, nothing calibrates
    many = np.arange(40)
    assert len(calibration_split(many, many, np.random.default_rng(2))[1]) == 8
    fit, cal = calibration_split(train, np.zeros(len(train), dtype=int), np.random.default_rng(3))
    assert np.array_equal(fit, train) and len(cal) == 0
