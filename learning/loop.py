"""The diagnose loop's steps compared: pooled contact F1 per step with episode-bootstrap intervals, and the
share of sim-only's gap to aligned that a step recovers (docs/closing-the-gap.md).

Every step scores the same frames (evaluate draws them from the params' seed, not from the models), so the
steps are compared paired: one episode resample serves every step's counts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from learning.metrics import f1_from_counts, f1_pooled_counts
from physics.stats import LEVEL, percentile_interval, resample

DRAWS = 1000


def _resampled_sums(counts: np.ndarray, episodes: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """(D, 3) summed counts of each draw: draws (D, E) index the unique episodes with replacement."""
    ids, inv = np.unique(episodes, return_inverse=True)
    per = np.zeros((len(ids), 3))
    np.add.at(per, inv, counts)
    return per[draws].sum(axis=1)


def _f1_rows(sums: np.ndarray) -> np.ndarray:
    return f1_from_counts(sums[:, 0], sums[:, 1], sums[:, 2])


def _repeats(c: np.ndarray | Sequence[np.ndarray]) -> list[np.ndarray]:
    """A count set's training runs: one (N, 3) array, or a list of them (seed repeats, the same frames)."""
    return [np.asarray(c, dtype=float)] if isinstance(c, np.ndarray) else [np.asarray(r, dtype=float) for r in c]


def compare_steps(
    counts: Mapping[str, np.ndarray | Sequence[np.ndarray]],
    episodes: np.ndarray,
    baseline: str,
    target: str,
    seed: int = 0,
    draws: int = DRAWS,
    changes_from: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """F1 of each named count set (the same frames, rows aligned) with its interval, and for each the
    recovery (F1 − F1[baseline]) / (F1[target] − F1[baseline]) with a paired interval (one episode draw
    for all sets); with `changes_from` (key → key), also F1[key] − F1[that key] with a paired interval.

    A set given as several training runs (seed repeats, listed in seed order) scores the mean of their F1s,
    and each draw also resamples its runs with replacement, so the intervals carry the training's spread as
    well as the episodes'; a single run's figures are those of the episodes alone.
    """
    rng = np.random.default_rng(seed)
    n_ep = len(np.unique(episodes))
    idx = resample(n_ep, draws, rng)
    runs = {k: _repeats(c) for k, c in counts.items()}
    # one run resample per run count, each from a stream of its own (single runs keep their episode draws, and
    # a step with another count moves no other draw): sets with the same seeds in the same order (steps
    # repeated at the same training seeds) resample the same seeds together, paired as their episodes are
    picks = {
        n: np.random.default_rng([seed, 1, n]).integers(0, n, size=(n, draws))
        for n in {len(r) for r in runs.values()}
        if n > 1
    }
    boot: dict[str, np.ndarray] = {}
    point: dict[str, float] = {}
    for k, reps in runs.items():
        per_run = np.stack([_f1_rows(_resampled_sums(r, episodes, idx)) for r in reps])  # (R, D)
        if len(reps) > 1:
            per_run = np.take_along_axis(per_run, picks[len(reps)], axis=0)
        boot[k] = per_run.mean(axis=0)
        point[k] = float(np.mean([f1_pooled_counts(r) for r in reps]))

    def interval(v: np.ndarray) -> list[float]:
        return list(percentile_interval(v, LEVEL))

    gap = boot[target] - boot[baseline]
    gap0 = point[target] - point[baseline]
    out: dict[str, Any] = {}
    for k in runs:
        rec = (boot[k] - boot[baseline]) / np.where(np.abs(gap) > 1e-12, gap, np.nan)
        out[k] = {
            "f1": point[k],
            "f1_ci": interval(boot[k]),
            "runs": len(runs[k]),
            "recovery": (point[k] - point[baseline]) / gap0 if abs(gap0) > 1e-12 else float("nan"),
            "recovery_ci": interval(rec),
        }
        if changes_from and k in changes_from:
            ref = changes_from[k]
            out[k] |= {"change": point[k] - point[ref], "change_ci": interval(boot[k] - boot[ref])}
    return out


def aligned_rows(
    steps: Sequence[Sequence[Mapping[str, Any]]], split: str, variant: str
) -> tuple[np.ndarray, list[list[np.ndarray]]] | None:
    """(episodes, per step the counts of each of its runs) of one split and variant, when every run of every
    step scored the same frames, else None. A step is the list of its records (one per training seed)."""
    rows = [[r["frames"].get(split, {}).get(variant) for r in runs] for runs in steps]
    flat = [r for runs in rows for r in runs]
    if not flat or any(r is None for r in flat):
        return None
    frames = [np.asarray(r["frame"]) for r in flat]
    if any(len(f) != len(frames[0]) or np.any(f != frames[0]) for f in frames):
        return None
    return np.asarray(flat[0]["episode"]), [[np.asarray(r["counts"], dtype=float) for r in runs] for runs in rows]
