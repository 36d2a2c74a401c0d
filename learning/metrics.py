"""Evaluation metrics in numpy (docs/design.md 7): contact F1 and force MSE (their intervals: physics/stats.py).

Conventions:
- Contact is binary at c >= 0.5 on both sides (the soft labels are thresholded like the predictions).
  `gt_threshold` sets the truth's threshold apart from the prediction's (a calibrated decision
  threshold thresholds the prediction only; the truth stays at 0.5).
- Pooled F1 pools all points of all frames: 2 TP / (2 TP + FP + FN).
- The empty case: F1 is NaN where neither the prediction nor the label has any contact (nothing to
  score), the same pooled and per frame (learning/evaluation.py follows the same rule, and its mean per
  frame ignores those frames). A frame or a pool with only false positives (or only false negatives)
  scores 0.
- Force MSE is the mean over points of the squared error vector norm |f_pred - f_gt|^2 (N^2), i.e.
  summed over x, y, z, not averaged; the normalized MSE divides it by the mean |f_gt|^2 over the same
  points (1.0 = as bad as predicting zero force everywhere; NaN when all labels are zero).
- `torque_from_forces`: the torque the point forces exert about the gripper origin, in the gripper
  frame G — the torque rows of `physics.socp.grasp_matrix` applied to the forces, so it compares with
  the tactile reference wrench's torque rows (`wrench_tac[:, 3:]`); `torque_correlation` is the paper's
  Fig. 5 bottom right check, predicted against reference torque, as one Pearson r.
"""

from __future__ import annotations

import math

import numpy as np

from physics.rotations import quat_to_matrix

THRESHOLD = 0.5


def confusion(
    pred: np.ndarray,
    gt: np.ndarray,
    threshold: float = THRESHOLD,
    axis: int | None = None,
    gt_threshold: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(TP, FP, FN) counts summed over `axis`: prediction at c >= threshold, truth at c >= gt_threshold
    (the same threshold unless given)."""
    p = np.asarray(pred) >= threshold
    g = np.asarray(gt) >= (threshold if gt_threshold is None else gt_threshold)
    tp = np.sum(p & g, axis=axis)
    fp = np.sum(p & ~g, axis=axis)
    fn = np.sum(~p & g, axis=axis)
    return tp, fp, fn


def f1_from_counts(tp: np.ndarray, fp: np.ndarray, fn: np.ndarray) -> np.ndarray:
    """2 TP / (2 TP + FP + FN) elementwise; NaN where the denominator is 0 (no contact on either side)
    or not finite (counts that do not exist, e.g. a model without a probability head)."""
    tp, fp, fn = (np.asarray(x, dtype=np.float64) for x in (tp, fp, fn))
    den = 2 * tp + fp + fn
    return np.divide(2 * tp, den, out=np.full(den.shape, np.nan), where=den > 0)


def f1_pooled_counts(counts: np.ndarray) -> float:
    """F1 of (N, 3) rows of (tp, fp, fn) summed; NaN without any positive on either side."""
    tp, fp, fn = np.asarray(counts, dtype=np.float64).reshape(-1, 3).sum(axis=0)
    return float(f1_from_counts(tp, fp, fn))


def f1_pooled(
    pred: np.ndarray, gt: np.ndarray, threshold: float = THRESHOLD, *, gt_threshold: float | None = None
) -> float:
    """F1 over all points pooled; NaN when neither side has any contact (nothing to score)."""
    return float(f1_from_counts(*confusion(pred, gt, threshold, None, gt_threshold)))


def f1_per_frame(
    pred: np.ndarray, gt: np.ndarray, threshold: float = THRESHOLD, *, gt_threshold: float | None = None
) -> np.ndarray:
    """F1 of each frame for (F, T) arrays -> (F,), NaN where a frame has no contact on either side."""
    p, g = np.asarray(pred).reshape(len(pred), -1), np.asarray(gt).reshape(len(gt), -1)
    return f1_from_counts(*confusion(p, g, threshold, 1, gt_threshold))


def force_mse(f_pred: np.ndarray, f_gt: np.ndarray) -> float:
    """Mean over points of |f_pred - f_gt|^2 (N^2), arrays (..., 3)."""
    d = np.asarray(f_pred, dtype=np.float64) - np.asarray(f_gt, dtype=np.float64)
    return float(np.mean(np.sum(d * d, axis=-1)))


def force_nmse(f_pred: np.ndarray, f_gt: np.ndarray) -> float:
    """force_mse / mean |f_gt|^2 (dimensionless); NaN when every label is zero."""
    g = np.asarray(f_gt, dtype=np.float64)
    ref = float(np.mean(np.sum(g * g, axis=-1)))
    return force_mse(f_pred, f_gt) / ref if ref > 0 else float("nan")


def torque_from_forces(points_world: np.ndarray, forces: np.ndarray, hand_pose: np.ndarray) -> np.ndarray:
    """Torque (F, 3) about the gripper origin in G of world-frame forces (F, P, 3) at world points (F, P, 3).

    hand_pose (F, 7) is the gripper pose in the world, position then quaternion xyzw. The result is
    sum_i r_i x f_i with r_i = R^T (p_i - t) and f_i rotated into G (R^T f_i), i.e. R^T sum (p_i - t) x f_i:
    exactly rows 3:6 of `physics.socp.grasp_matrix(points, pose) @ forces.ravel()`, the convention of
    the tactile reference wrench. A single frame ((P, 3), (P, 3), (7,)) gives (3,).
    """
    pts = np.asarray(points_world, dtype=np.float64)
    f = np.asarray(forces, dtype=np.float64)
    pose = np.asarray(hand_pose, dtype=np.float64)
    single = pose.ndim == 1
    if single:
        pts, f, pose = pts[None], f[None], pose[None]
    if pts.shape != f.shape or pts.ndim != 3 or pts.shape[-1] != 3:
        raise ValueError(f"points {pts.shape} and forces {f.shape} must both be (F, P, 3)")
    if pose.shape != (len(pts), 7):
        raise ValueError(f"hand_pose {pose.shape} must be ({len(pts)}, 7)")
    rot = quat_to_matrix(pose[:, 3:7])  # (F, 3, 3), G → world
    tau_world = np.cross(pts - pose[:, None, :3], f).sum(axis=1)  # (F, 3)
    tau = np.einsum("fji,fj->fi", rot, tau_world)  # R^T tau
    return tau[0] if single else tau


def torque_correlation(pred: np.ndarray, ref: np.ndarray) -> float:
    """Pearson r between predicted and reference torques, all components of all frames pooled.

    Frames where either side is non-finite are dropped; NaN when fewer than two values remain or
    either side is constant (no correlation to speak of).
    """
    p = np.asarray(pred, dtype=np.float64).ravel()
    r = np.asarray(ref, dtype=np.float64).ravel()
    if p.shape != r.shape:
        raise ValueError(f"pred {np.shape(pred)} and ref {np.shape(ref)} differ in shape")
    ok = np.isfinite(p) & np.isfinite(r)
    p, r = p[ok], r[ok]
    if len(p) < 2:
        return float("nan")
    dp, dr = p - p.mean(), r - r.mean()
    den = math.sqrt(float(dp @ dp) * float(dr @ dr))
    if not den > 0.0:
        return float("nan")
    return float(np.clip((dp @ dr) / den, -1.0, 1.0))
