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


def sim_splits(episode_tool: np.ndarray, val_fraction: float, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """{'train', 'test'} episode indices; test = every episode of a random val_fraction of the tools."""
    tools = np.unique(episode_tool)
    n_test = int(round(val_fraction * len(tools))) if len(tools) > 1 else 0
    test_tools = rng.permutation(tools)[:n_test]
    test = np.isin(episode_tool, test_tools)
    return {"train": np.flatnonzero(~test), "test": np.flatnonzero(test)}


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


def calibration_split(train: np.ndarray, groups: np.ndarray, rng: np.random.Generator,
                      fraction: float = CALIBRATION_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """(fit, calibration) episode indices of the training episodes `train`, `groups[i]` the group of
    episode train[i]: calibration = every episode of round(fraction * groups) groups, at least one
    when there are two or more (a single group is all there is to fit: calibration is then empty)."""
    names = np.unique(groups)
    n = max(1, int(round(fraction * len(names)))) if len(names) > 1 else 0
    held = np.isin(groups, rng.permutation(names)[:n])
    return np.sort(train[~held]), np.sort(train[held])
