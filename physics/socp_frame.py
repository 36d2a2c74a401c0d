"""One frame of the SOCP (physics.socp): the grasp matrix G and the tool weight's wrench, in G about its origin,
the candidate selection, and the checks of a frame's inputs (shapes, finiteness) before any solve."""

from __future__ import annotations

import math

import numpy as np

from physics.rotations import quat_to_matrix

GRAVITY = 9.81


def _rotation_t(q: np.ndarray) -> np.ndarray:
    """R^T (world → G) of one quaternion xyzw: quat_to_matrix's formula on Python floats (a 3x3 in numpy's
    vector ops costs more than the whole grasp matrix); quat_to_matrix itself for a zero or non-finite q."""
    x, y, z, w = q.tolist()
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not (norm > 0.0 and math.isfinite(norm)):
        return quat_to_matrix(q).T
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
    return np.array(
        [
            [1 - 2 * (yy + zz), 2 * (xy + wz), 2 * (xz - wy)],
            [2 * (xy - wz), 1 - 2 * (xx + zz), 2 * (yz + wx)],
            [2 * (xz + wy), 2 * (yz - wx), 1 - 2 * (xx + yy)],
        ]
    )


def grasp_matrix(points_world: np.ndarray, hand_pose: np.ndarray) -> np.ndarray:
    """G (6, 3n): world-frame point forces at world points (n, 3) → wrench on the gripper in G about its origin."""
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    pose = np.asarray(hand_pose, dtype=np.float64)
    rot_t = _rotation_t(pose[3:7])  # world → G
    r = (pts - pose[:3]) @ rot_t.T  # (n, 3) in G
    # G[:, 3i + k] = [R^T e_k ; [r_i]x R^T e_k], written row by row: out[a, i, k]
    out = np.empty((6, len(pts), 3))
    out[:3] = rot_t[:, None, :]
    rx, ry, rz = r[:, 0:1], r[:, 1:2], r[:, 2:3]
    np.subtract(ry * rot_t[2], rz * rot_t[1], out=out[3])
    np.subtract(rz * rot_t[0], rx * rot_t[2], out=out[4])
    np.subtract(rx * rot_t[1], ry * rot_t[0], out=out[5])
    return out.reshape(6, 3 * len(pts))


def gravity_wrench(
    hand_pose: np.ndarray, mass: float, com_world: np.ndarray | None, gravity: float = GRAVITY
) -> np.ndarray:
    """The tool weight's wrench on the gripper (6,), in G about G's origin; zero when mass is 0 or com unknown."""
    if mass == 0.0 or com_world is None:
        return np.zeros(6)
    weight = np.array([0.0, 0.0, -mass * gravity])
    return grasp_matrix(np.asarray(com_world, dtype=np.float64)[None], hand_pose) @ weight


def select_candidates(prob: np.ndarray, max_points: int, min_prob: float = 0.0) -> np.ndarray:
    """Mask (..., P) of at most max_points points per row with c > min_prob, the highest c first; ties go
    to the lower index (stable sort), so the choice is deterministic."""
    prob = np.asarray(prob, dtype=np.float64)
    order = np.argsort(-prob, axis=-1, kind="stable")
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.broadcast_to(np.arange(prob.shape[-1]), prob.shape), axis=-1)
    return (prob > min_prob) & (rank < max_points)


FrameArrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]


def frame_arrays(
    points: np.ndarray,
    normals: np.ndarray,
    prob: np.ndarray,
    hand_pose: np.ndarray,
    w_tac: np.ndarray,
    com: np.ndarray | None,
) -> FrameArrays:
    """Float arrays of one frame's inputs, or ValueError naming the one with the wrong shape."""
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    c = np.asarray(prob, dtype=np.float64)
    pose = np.asarray(hand_pose, dtype=np.float64)
    w = np.asarray(w_tac, dtype=np.float64)
    com = None if com is None else np.asarray(com, dtype=np.float64)
    n = len(c) if c.ndim == 1 else -1
    for name, arr, shape in (
        ("prob", c, (n,)),
        ("points", pts, (n, 3)),
        ("normals", nrm, (n, 3)),
        ("hand_pose", pose, (7,)),
        ("w_tac", w, (6,)),
        ("com", com, (3,)),
    ):
        if arr is not None and arr.shape != shape:
            raise ValueError(f"{name} has shape {arr.shape}, expected {shape}")
    return pts, nrm, c, pose, w, com


def first_non_finite(
    pts: np.ndarray,
    nrm: np.ndarray,
    c: np.ndarray,
    pose: np.ndarray,
    w: np.ndarray,
    mass: object,
    com: np.ndarray | None,
) -> str:
    """'' when every input is finite, else 'non-finite values in <name>' for the first one that is not."""
    try:  # one sum: NaN and inf propagate (inf − inf is NaN); only if it is not finite, look closer
        total = float(pts.sum() + nrm.sum() + c.sum() + pose.sum() + w.sum()) + float(mass)
        if com is not None:
            total += float(com.sum())
        if math.isfinite(total):
            return ""
    except (TypeError, ValueError):
        pass
    arrays = {"points": pts, "normals": nrm, "prob": c, "hand_pose": pose, "w_tac": w, "mass": mass, "com": com}
    for name, arr in arrays.items():
        if arr is None:
            continue
        try:
            finite = bool(np.all(np.isfinite(arr)))
        except TypeError:
            return f"{name} is not a number"
        if not finite:
            return f"non-finite values in {name}"
    return ""  # finite values whose sum overflowed
