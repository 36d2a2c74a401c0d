"""The near-surface contrasts over training seeds: judged on the near frames alone, refused across other cuts."""

from __future__ import annotations

import numpy as np
import pytest

from learning.evaluation import FrameScores
from learning.seed_runs import NEAR_SURFACE, SplitRun, check_same_frames, judge_near_surface

EPISODES = 8
NEAR = np.tile([True, True, False], EPISODES)  # 3 frames an episode, 2 of them near the surface
EPISODE = np.repeat(np.arange(EPISODES), 3)


def _scores(tp_near: float, tp_far: float, rng: np.random.Generator) -> FrameScores:
    """Per frame 10 truth points: tp of them found (noisy), the rest missed and as many false alarms."""
    tp = np.where(NEAR, tp_near, tp_far) + rng.uniform(-0.5, 0.5, NEAR.size)
    miss = 10.0 - tp
    ones = np.ones(NEAR.size)
    return FrameScores(
        tp=tp, fp=miss, fn=miss, sq_err=ones, gt_sq=ones, points=ones, tp_cal=tp, fp_cal=miss, fn_cal=miss
    )


def _run(seed: int, touch_near: float, near: np.ndarray = NEAR) -> dict[str, SplitRun]:
    rng = np.random.default_rng(seed)
    scores = {
        "aligned": _scores(5.0 + touch_near, 6.0, rng),
        "no-tactile": _scores(5.0, 7.0, rng),  # better far from the surface: geometry decides there
        "real-only": _scores(5.0, 7.0, rng),
    }
    return {"real_scraper": SplitRun(np.arange(NEAR.size), EPISODE, "oracle", scores, near)}


def _verdicts(runs: list[dict[str, SplitRun]]) -> dict[str, str]:
    return {r["key"]: r["verdict"] for r in judge_near_surface(runs, 400, 0, 0.95)}


def test_touch_that_wins_near_the_surface_holds_there_though_it_loses_far_from_it():
    keys = {o.key for o in NEAR_SURFACE if o.split == "real_scraper"}
    verdicts = _verdicts([_run(s, 2.0) for s in range(4)])
    assert set(verdicts) == keys and set(verdicts.values()) == {"holds"}
    # no gain near the surface: the contrast fails (the far frames, where no-tactile is better, do not count)
    assert set(_verdicts([_run(s, -1.0) for s in range(4)]).values()) == {"fails"}


def test_runs_without_the_cut_judge_nothing_and_other_cuts_are_refused():
    assert judge_near_surface([_run(s, 2.0, near=None) for s in range(3)], 100, 0, 0.95) == []
    other = NEAR.copy()
    other[0] = False
    with pytest.raises(ValueError, match="near_surface"):
        check_same_frames({"seed-0": _run(0, 2.0), "seed-1": _run(1, 2.0, near=other)})
    with pytest.raises(ValueError, match="near-surface cut: expected present"):
        check_same_frames({"seed-0": _run(0, 2.0), "seed-1": _run(1, 2.0, near=None)})
