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


def test_sim_test_tools_are_drawn_per_category() -> None:
    # 3 categories x 4 tools x 2 episodes: a fifth of the tools is one tool of every category
    episode_tool = np.repeat(np.arange(12), 2)
    category = episode_tool // 4
    for seed in range(20):
        s = sim_splits(episode_tool, 0.2, np.random.default_rng(seed), category)
        test_tools = np.unique(episode_tool[s["test"]])
        assert sorted(test_tools // 4) == [0, 1, 2]
        assert not set(test_tools) & set(episode_tool[s["train"]])
    # a category of one tool stays in training (there is nothing to hold it out against)
    s = sim_splits(np.arange(5), 0.2, np.random.default_rng(0), np.array([0, 0, 0, 0, 1]))
    assert 4 in s["train"] and len(s["test"]) == 1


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
    # strata: one group of every stratum with two or more groups
    fit, cal = calibration_split(train, groups, np.random.default_rng(4), strata=np.array([0] * 6 + [1] * 4))
    assert len(set(cal // 2) & {0, 1, 3}) == 1 and len(set(cal // 2) & {4, 5}) == 1
    assert len(cal) == 4
