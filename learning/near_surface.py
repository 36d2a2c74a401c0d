"""Near-surface frames: where the rig's own geometry cannot tell a touching tool from a hovering one (issue 28).

A model that sees the tool's points in their recorded pose beside the recorded table can decide most frames from
the geometry alone: a tool 2 cm above the table touches nothing, a tool whose points sit well below it touches.
Only a frame whose clearance lies within the rig's geometric uncertainty of the surface leaves the question open,
and there the tactile field is the one input that can answer it. Scoring the variants on those frames apart from
the rest measures how much touch adds where the geometry cannot decide.

The clearance of a frame is what the rig sees: the smallest signed height of the observed tool points (the points
the model gets, in the frame's pose as recorded) above the surface as measured, negative below it. A real rig
knows its table as a plane (`table_clearance`: the measured table height, z up); the simulator knows its
environment exactly, and the signed distances label-prob stored for the same points give it
(`sdf_clearance`), carrot and all. Nothing here reads an oracle: the split is a rig's to draw.

A frame is near-surface when |clearance| <= band (`near_surface_mask`, the band inclusive: a tool exactly at
the band is still within the rig's uncertainty); the rest are far frames, where the geometry decides.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from learning.evaluation import FrameScores, compare, flat_metrics, subset_scores

#: the two halves of a split, in the order they are reported, by their metrics.json component
SUBSETS = ("near_surface", "far_surface")


def plane_clearance(points: np.ndarray, origin: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(F,) the smallest signed height of each frame's points (F, P, 3) above the plane through `origin` with
    `normal` (each (3,) or (F, 3); the normal need not be unit length): positive above, negative below."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[-1] != 3 or pts.shape[1] == 0:
        raise ValueError(f"points: expected shape (frames, points >= 1, 3), found {pts.shape}")
    n = np.broadcast_to(np.asarray(normal, dtype=np.float64), (len(pts), 3))
    length = np.linalg.norm(n, axis=-1)
    if not np.all(length > 0):
        raise ValueError("normal: expected a non-zero vector, found a zero one")
    unit = n / length[:, None]
    o = np.broadcast_to(np.asarray(origin, dtype=np.float64), (len(pts), 3))
    height = np.einsum("fpj,fj->fp", pts - o[:, None, :], unit)
    return height.min(axis=1)


def table_clearance(points_world: np.ndarray, table_z: np.ndarray | float) -> np.ndarray:
    """(F,) clearance above a level table top at height table_z (scalar or (F,)), the world's z up."""
    pts = np.asarray(points_world, dtype=np.float64)
    z = np.broadcast_to(np.asarray(table_z, dtype=np.float64), pts.shape[:1])
    origin = np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=1)
    return plane_clearance(pts, origin, np.array([0.0, 0.0, 1.0]))


def sdf_clearance(sdf: np.ndarray) -> np.ndarray:
    """(F,) clearance from signed distances (F, P) of a frame's points to its environment (negative inside)."""
    return np.asarray(sdf, dtype=np.float64).min(axis=1)


def near_surface_mask(clearance: np.ndarray, band: float) -> np.ndarray:
    """(F,) bool: the frames whose clearance is within `band` (m) of the surface, either side, the band inclusive."""
    if not band >= 0:
        raise ValueError(f"band: expected a length >= 0 (m), found {band}")
    return np.abs(np.asarray(clearance, dtype=np.float64)) <= band


def contact_rates(s: FrameScores) -> tuple[float, float]:
    """(base rate, contact frames): the share of the truth's points in contact (c >= 0.5), and the share of frames
    with any, read from one variant's counts (TP + FN is the truth's contact, whatever the prediction); NaN, NaN
    for no frame or counts that are NaN (a model without a probability head)."""
    truth = s.tp + s.fn
    if not len(truth) or not np.all(np.isfinite(truth)):
        return float("nan"), float("nan")
    return float(truth.sum() / s.points.sum()), float(np.mean(truth > 0))


def surface_metrics(
    split: str,
    scores: Mapping[str, FrameScores],
    episode: np.ndarray,
    near: np.ndarray,
    suffix: str,
    reference: str,
    draws: int,
    rng: np.random.Generator,
    level: float,
) -> tuple[dict[str, float], dict[str, dict[str, dict[str, dict[str, float]]]]]:
    """The split's scores on its near-surface frames and on the rest, every variant paired with `reference` over
    the episodes as `compare` does (the draws of the near frames, then of the far frames, from `rng`).

    Returns the flat metrics — `{split}.{subset}.frames`, `.episodes`, `.base_rate{suffix}`,
    `.contact_frames{suffix}`, and `{split}.{subset}.{variant}.{metric}{suffix}` with its `.diff`, `.diff_lo`,
    `.diff_hi`, `.p` — and `compare`'s results per subset (for the tables; a subset without frames has none).
    `scores` hold one row per frame of `episode` and `near`."""
    near = np.asarray(near, dtype=bool)
    if len(near) != len(episode):
        raise ValueError(f"near: expected one entry per scored frame ({len(episode)}), found {len(near)}")
    metrics: dict[str, float] = {}
    results: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for subset, mask in zip(SUBSETS, (near, ~near), strict=True):
        prefix = f"{split}.{subset}"
        metrics[f"{prefix}.frames"] = float(mask.sum())
        metrics[f"{prefix}.episodes"] = float(len(np.unique(episode[mask])))
        part = {v: subset_scores(s, mask) for v, s in scores.items()}
        # any variant with a probability head reads the same truth
        rates = next((contact_rates(s) for s in part.values() if np.all(np.isfinite(s.tp))), (float("nan"),) * 2)
        metrics[f"{prefix}.base_rate{suffix}"], metrics[f"{prefix}.contact_frames{suffix}"] = rates
        if not mask.any():
            continue
        results[subset] = compare(part, episode[mask], reference, draws, rng, level)
        metrics.update(flat_metrics(prefix, results[subset], suffix, reference))
    return metrics, results
