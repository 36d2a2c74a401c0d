"""How good a world's pseudo-labels are: label-real's contact probability and SOCP forces scored against the world's
oracle, per tool category, on every frame and on the frames the labeller marked valid (`scf world labels`), and the
touch gate frame by frame: of the frames it calls contact, the share where the oracle has contact (precision), and of
the oracle's contact frames, the share it calls (recall); a gate that calls hovering frames contact teaches the models
that touch does not matter (docs/decisions.md #64).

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
    in_contact: np.ndarray | None = None,
) -> list[dict[str, Any]]:
    """Per category present: frames, valid frames, F1 and force nMSE on all frames and on the valid ones, and with
    `in_contact` (F,) the gate's frame-level precision and recall against the oracle's contact frames (any point at
    c >= 0.5; NaN where nothing is called or nothing touches). prob (F, P), force (F, P, 3) the pseudo-labels; valid,
    category (F,); the oracle's alike."""
    touching = (np.asarray(oracle_prob) >= 0.5).any(axis=1)
    rows = []
    for c, name in enumerate(names):
        on = np.asarray(category) == c
        if not on.any():
            continue
        row: dict[str, Any] = {"category": name, "frames": int(on.sum()), "valid": int((on & valid).sum())}
        for tag, sel in (("all", on), ("valid", on & valid)):
            est = label_scores(prob[sel], force[sel], oracle_prob[sel], oracle_force[sel])
            row[f"f1_{tag}"], row[f"force_nmse_{tag}"] = est["f1"], est["force_nmse"]
        if in_contact is not None:
            called, truth = np.asarray(in_contact, dtype=bool)[on], touching[on]
            hits = float((called & truth).sum())
            row["gate_precision"] = hits / called.sum() if called.any() else float("nan")
            row["gate_recall"] = hits / truth.sum() if truth.any() else float("nan")
        rows.append(row)
    return rows
