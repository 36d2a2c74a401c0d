"""How good a world's pseudo-labels are: label-real's contact probability and SOCP forces scored against the world's
oracle, per tool category, on every frame and on the frames the labeller marked valid (`scf world labels`).

The same pooled metrics as the evaluation (learning/evaluation.py): F1 at c >= 0.5 on both sides, force nMSE
against the oracle's forces (1 = labelling no force at all).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from learning.evaluation import frame_scores, point_estimates


def label_scores(
    prob: np.ndarray, force: np.ndarray, oracle_prob: np.ndarray, oracle_force: np.ndarray
) -> dict[str, float]:
    """Pooled F1 and force nMSE of pseudo-labels (F, P) / (F, P, 3) against the oracle's; NaN without frames."""
    if not len(prob):
        return {"f1": float("nan"), "force_nmse": float("nan")}
    est = point_estimates(frame_scores(prob, oracle_prob, force, oracle_force))
    return {"f1": est["f1"], "force_nmse": est["force_nmse"]}


def label_quality(
    prob: np.ndarray,
    force: np.ndarray,
    valid: np.ndarray,
    oracle_prob: np.ndarray,
    oracle_force: np.ndarray,
    category: np.ndarray,
    names: Sequence[str],
) -> list[dict[str, Any]]:
    """Per category present: frames, valid frames, F1 and force nMSE on all frames and on the valid ones.
    prob (F, P), force (F, P, 3) the pseudo-labels; valid, category (F,); the oracle's alike."""
    rows = []
    for c, name in enumerate(names):
        on = np.asarray(category) == c
        if not on.any():
            continue
        row: dict[str, Any] = {"category": name, "frames": int(on.sum()), "valid": int((on & valid).sum())}
        for tag, sel in (("all", on), ("valid", on & valid)):
            est = label_scores(prob[sel], force[sel], oracle_prob[sel], oracle_force[sel])
            row[f"f1_{tag}"], row[f"force_nmse_{tag}"] = est["f1"], est["force_nmse"]
        rows.append(row)
    return rows
