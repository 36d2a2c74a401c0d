"""The diagnose loop's steps compared: pooled contact F1 per step with episode-bootstrap intervals, and the
share of sim-only's gap to aligned that a step recovers (docs/closing-the-gap.md).

Every step scores the same frames (evaluate draws them from the params' seed, not from the models), so the
steps are compared paired: one episode resample serves every step's counts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from learning.metrics import f1_from_counts

DRAWS = 1000
LEVEL = 0.95


def pooled_f1(counts: np.ndarray) -> float:
    """F1 of summed (tp, fp, fn) rows; NaN without any positive on either side."""
    return float(_f1_rows(np.asarray(counts, dtype=float).reshape(-1, 3).sum(axis=0, keepdims=True))[0])


def _resampled_sums(counts: np.ndarray, episodes: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """(D, 3) summed counts of each draw: draws (D, E) index the unique episodes with replacement."""
    ids, inv = np.unique(episodes, return_inverse=True)
    per = np.zeros((len(ids), 3))
    np.add.at(per, inv, counts)
    return per[draws].sum(axis=1)


def _f1_rows(sums: np.ndarray) -> np.ndarray:
    return f1_from_counts(sums[:, 0], sums[:, 1], sums[:, 2])


def compare_steps(counts: Mapping[str, np.ndarray], episodes: np.ndarray, baseline: str, target: str,
                  seed: int = 0, draws: int = DRAWS) -> dict[str, Any]:
    """F1 of each named count set (the same frames, rows aligned) with its interval, and for each the
    recovery (F1 − F1[baseline]) / (F1[target] − F1[baseline]) with a paired interval (one episode draw
    for all sets)."""
    rng = np.random.default_rng(seed)
    n_ep = len(np.unique(episodes))
    idx = rng.integers(0, n_ep, size=(draws, n_ep))
    q = [(1 - LEVEL) / 2, (1 + LEVEL) / 2]
    boot = {k: _f1_rows(_resampled_sums(np.asarray(c, dtype=float), episodes, idx)) for k, c in counts.items()}
    gap = boot[target] - boot[baseline]
    gap0 = pooled_f1(counts[target]) - pooled_f1(counts[baseline])
    out: dict[str, Any] = {}
    for k, c in counts.items():
        f1 = pooled_f1(c)
        rec = (boot[k] - boot[baseline]) / np.where(np.abs(gap) > 1e-12, gap, np.nan)
        out[k] = {"f1": f1, "f1_ci": [float(v) for v in np.nanquantile(boot[k], q)],
                  "recovery": float((f1 - pooled_f1(counts[baseline])) / gap0) if abs(gap0) > 1e-12 else float("nan"),
                  "recovery_ci": [float(v) for v in np.nanquantile(rec, q)] if np.isfinite(rec).any() else [float("nan")] * 2}
    return out


def aligned_rows(steps: Sequence[Mapping[str, Any]], split: str, variant: str) -> tuple[np.ndarray, list[np.ndarray]] | None:
    """(episodes, counts per step) of one split and variant when every step scored the same frames, else None."""
    rows = [s["frames"].get(split, {}).get(variant) for s in steps]
    if any(r is None for r in rows):
        return None
    frames = [np.asarray(r["frame"]) for r in rows]
    if any(len(f) != len(frames[0]) or np.any(f != frames[0]) for f in frames):
        return None
    return np.asarray(rows[0]["episode"]), [np.asarray(r["counts"], dtype=float) for r in rows]
