"""Replay of a measured episode through the model's pads (DESIGN 8.1): loads from the measured motion.

The rig measures the hand and the tool poses; the tool's pose in the gripper frame, relative to its rest
pose before contact, is the in-hand displacement delta the pad model turns into marker loads. So the
model's sensor can be driven by exactly what was measured, without re-simulating the contact.
"""

from __future__ import annotations

import numpy as np

from physics.rotations import matrix_to_rotvec, quat_to_matrix


def in_hand_pose(hand_pose: np.ndarray, tool_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tool frame in the gripper frame G per frame: rotation (F, 3, 3) and translation (F, 3)."""
    r_h, r_t = quat_to_matrix(hand_pose[:, 3:]), quat_to_matrix(tool_pose[:, 3:])
    r = np.matmul(r_h.transpose(0, 2, 1), r_t)
    p = np.einsum("fji,fj->fi", r_h, tool_pose[:, :3] - hand_pose[:, :3])
    return r, p


def in_hand_delta(hand_pose: np.ndarray, tool_pose: np.ndarray, rest_frames: int) -> np.ndarray:
    """delta (F, 6) = (translation, rotation vector) in G of the tool relative to its rest pose in the hand.

    The rest pose is the in-hand pose of the first `rest_frames` frames (before contact), so the grip's
    own offset is not read as load; delta = 0 there up to the tracking noise.
    """
    r, p = in_hand_pose(hand_pose, tool_pose)
    n = max(1, min(rest_frames, len(r)))
    # rest rotation: the projection of the mean rotation back onto SO(3) (SVD), robust to noise
    u, _, vt = np.linalg.svd(r[:n].mean(axis=0))
    r0 = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    p0 = p[:n].mean(axis=0)
    # B = A A0^-1: the grasp frame's displacement in G (the scene's convention, physics.scene)
    r_b = np.matmul(r, r0.T)
    t_b = p - np.einsum("fij,j->fi", r_b, p0)
    return np.concatenate([t_b, matrix_to_rotvec(r_b)], axis=1)


def phases_from_signal(in_contact: np.ndarray) -> np.ndarray:
    """0 before the first in-contact frame, 2 after the last, 1 between (as physics.scene records it)."""
    idx = np.flatnonzero(in_contact)
    phase = np.ones(len(in_contact), dtype=np.int8)
    if idx.size == 0:
        return np.zeros(len(in_contact), dtype=np.int8)
    phase[: idx[0]] = 0
    phase[idx[-1] + 1 :] = 2
    return phase
