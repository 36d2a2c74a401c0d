"""Which episodes train, validate and test (docs/design.md 7): one definition for training and evaluation.

sim: whole tools are held out (the paper's "held-out sim tools"); their episodes are the validation set
during training and the `sim` test split afterwards.
calibration: inside the training episodes, every episode of a fifth of the groups (sim: tools, real:
episodes) is held out of fitting; the decision threshold is chosen there, on frames of tools / episodes
the model never fitted (frames of a fitted episode are near-copies of fitted frames, and a threshold
tuned on them overshoots).
real: the model is aligned on scrapers at the training heights only; scrapers of held-out episodes and
at the held-out heights form `real_scraper`, every crayon episode `real_crayon` (the class unseen in
real training), every peeler episode `real_peeler` (qualitative).
"""

from __future__ import annotations

import numpy as np

CATEGORIES = ("scraper", "crayon", "peeler")


def sim_splits(
    episode_tool: np.ndarray, val_fraction: float, rng: np.random.Generator, episode_category: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """{'train', 'test'} episode indices; test = every episode of a val_fraction of the tools, drawn per
    category when episode_category is given (every category with two or more tools then has a test
    tool: a random draw of 2 tools from 12 leaves one category out of the sim score half the time)."""
    held = held_out_groups(episode_tool, val_fraction, rng, episode_category)
    test = np.isin(episode_tool, held)
    return {"train": np.flatnonzero(~test), "test": np.flatnonzero(test)}


def held_out_groups(
    groups: np.ndarray,
    fraction: float,
    rng: np.random.Generator,
    strata: np.ndarray | None = None,
    at_least_one: bool = False,
) -> np.ndarray:
    """round(fraction * n) of the distinct groups (at least one of two or more when at_least_one); with
    strata (one per entry of groups), that many per stratum and at least one of every stratum of two or
    more groups, unless no stratum has two (the tiny configs: one tool per category), where the draw is
    over all groups at once."""
    groups = np.asarray(groups)
    by_stratum = [np.unique(groups[np.asarray(strata) == s]) for s in np.unique(strata)] if strata is not None else []
    if any(len(names) > 1 for names in by_stratum):
        counts = [_count(len(names), fraction, at_least_one=fraction > 0) for names in by_stratum]
    else:
        by_stratum = [np.unique(groups)]
        counts = [_count(len(by_stratum[0]), fraction, at_least_one)]
    held = [rng.permutation(names)[:n] for names, n in zip(by_stratum, counts, strict=True)]
    return np.sort(np.concatenate(held))


def _count(n: int, fraction: float, at_least_one: bool) -> int:
    """round(fraction * n) of n groups (at least one when at_least_one); none of a single group."""
    if n <= 1:
        return 0
    k = int(round(fraction * n))
    return max(1, k) if at_least_one else k


def real_splits(
    episode_category: np.ndarray,
    episode_table_z: np.ndarray,
    train_heights: tuple[float, ...],
    held_out_heights: tuple[float, ...],
    val_fraction: float,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """{'train', 'real_scraper', 'real_crayon', 'real_peeler'} episode indices (measured heights carry
    an error, so an episode belongs to the nearest of the declared heights)."""
    heights = np.array([*train_heights, *held_out_heights])
    nearest = np.abs(np.asarray(episode_table_z)[:, None] - heights[None, :]).argmin(axis=1)
    at_train_height = nearest < len(train_heights)
    scraper = episode_category == CATEGORIES.index("scraper")
    candidates = np.flatnonzero(scraper & at_train_height)
    n_val = int(round(val_fraction * len(candidates))) if len(candidates) > 1 else 0
    val = rng.permutation(candidates)[:n_val]
    train = np.setdiff1d(candidates, val)
    return {
        "train": train,
        "real_scraper": np.sort(np.concatenate([val, np.flatnonzero(scraper & ~at_train_height)])),
        "real_crayon": np.flatnonzero(episode_category == CATEGORIES.index("crayon")),
        "real_peeler": np.flatnonzero(episode_category == CATEGORIES.index("peeler")),
    }


#: fraction of the training groups (sim tools, real episodes) whose episodes calibrate the threshold
CALIBRATION_FRACTION = 0.2


def calibration_split(
    train: np.ndarray,
    groups: np.ndarray,
    rng: np.random.Generator,
    fraction: float = CALIBRATION_FRACTION,
    strata: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(fit, calibration) episode indices of the training episodes `train`, `groups[i]` the group of
    episode train[i]: calibration = every episode of round(fraction * groups) groups (per stratum when
    strata is given), at least one when there are two or more (a single group is all there is to fit:
    calibration is then empty)."""
    held = np.isin(groups, held_out_groups(groups, fraction, rng, strata, at_least_one=True))
    return np.sort(train[~held]), np.sort(train[held])
