"""The rest field: is the gel's state before contact inside what the simulator produces?

Diagnose compares each episode relative to its rest, so a constant field (a preload unlike the
simulator's, a gel reference taken at another preload, a depth baseline of the camera) never reaches its
residual. The contact model reads absolute marker fields, in which the rest field is the largest part:
a model trained on the simulator's rest fields sees a phantom contact in every measured frame. This check
compares the rest fields themselves (the measured ones at the calibration's scale, as the model sees
them) with the simulator's, per episode.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

#: per-episode statistics of the rest field (means over both pads' markers), in the model's pad frame
REST_STATISTICS = ("depth", "shear_x", "shear_y")
#: the simulator's range: its central COVERAGE of episodes
COVERAGE = 0.99
#: share of measured episodes outside that range from which the rest field is flagged (at COVERAGE, a
#: measured set drawn like the simulator's has ~1 % outside)
FLAG_SHARE = 0.25
#: the remedy: the model reads the marker fields relative to the episode's rest (docs/robustness.md)
REMEDY = {"train.tactile_reference": "rest"}


def rest_statistics(rows: Callable[[int, int], np.ndarray], offsets: np.ndarray, rest_frames: int) -> np.ndarray:
    """(E, 3) depth, shear_x, shear_y means of each non-empty episode's rest field (its first frames);
    `rows(lo, hi)`: marker frames lo..hi (a RowReader's `read`, or an array's slice)."""
    out = []
    for lo, hi in zip(offsets[:-1], offsets[1:], strict=True):
        if hi > lo:
            rest = np.asarray(rows(int(lo), int(min(hi, lo + rest_frames))), dtype=float).mean(axis=0)  # (2, 63, 3)
            out.append([rest[..., 2].mean(), rest[..., 0].mean(), rest[..., 1].mean()])
    return np.array(out).reshape(-1, 3)


def compare_rest(sim: np.ndarray, measured: np.ndarray) -> dict[str, Any]:
    """The `rest` block of diagnose.json: per statistic the simulator's range and median, the measured
    quartiles and the share of measured episodes outside the range; `flag` and the `remedy` when raised."""
    lo_q, hi_q = (1.0 - COVERAGE) / 2, (1.0 + COVERAGE) / 2
    stats: dict[str, Any] = {}
    for k, name in enumerate(REST_STATISTICS):
        lo, hi = np.quantile(sim[:, k], [lo_q, hi_q])
        outside = float(np.mean((measured[:, k] < lo) | (measured[:, k] > hi))) if len(measured) else 0.0
        stats[name] = {
            "sim_range": [float(lo), float(hi)],
            "sim_median": float(np.median(sim[:, k])),
            "measured_quartiles": [float(v) for v in np.quantile(measured[:, k], [0.25, 0.5, 0.75])]
            if len(measured)
            else [],
            "outside": outside,
        }
    worst = max(REST_STATISTICS, key=lambda n: stats[n]["outside"])
    flag = bool(stats[worst]["outside"] >= FLAG_SHARE)
    return {
        "statistics": stats,
        "worst": worst,
        "flag": flag,
        "coverage": COVERAGE,
        "sim_episodes": int(len(sim)),
        "measured_episodes": int(len(measured)),
        "remedy": dict(REMEDY) if flag else {},
    }
