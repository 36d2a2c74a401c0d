"""Replay of a measured episode through the model's pads (docs/design.md 8.1): loads from the measured motion.

The rig measures the hand and the tool poses; the tool's pose in the gripper frame, relative to its rest
pose before contact, is the in-hand displacement delta the pad model turns into marker loads. So the
model's sensor can be driven by exactly what was measured, without re-simulating the contact.

Poses only show the motion since rest, not the deformation the grip already carries at rest (the tool
sags in the hand under its weight). That rest deformation is read from the rest markers by the inverse
linear model and composed with the motion: markers are linear in the deformation, but composing a
rotation with an offset is not, so dropping it leaves a residual of (R - I) x rest offset — tens of µm
in depth when a scraper turns 0.06 rad in the hand.
"""

from __future__ import annotations

import numpy as np

from physics.pads import PAD_AXES, PadModel
from physics.rotations import matrix_to_rotvec, quat_to_matrix, rotvec_to_matrix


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


def rest_deformation(rest_markers: np.ndarray, pad: PadModel) -> np.ndarray:
    """The grasp deformation delta (6,) that explains a rest marker field (2, 63, 3) under the linear model.

    Shear is the tangential motion of the tool material over each marker; depth is a common preload
    offset minus the normal motion. Least squares over all 378 channels (7 unknowns).
    """
    a = np.zeros((2, 63, 3, 7))
    a[..., :6] = marker_jacobian(pad)
    a[..., 2, 6] = 1.0
    sol, *_ = np.linalg.lstsq(a.reshape(-1, 7), np.asarray(rest_markers, dtype=float).reshape(-1), rcond=None)
    return sol[:6]


def marker_jacobian(pad: PadModel) -> np.ndarray:
    """d(marker field)/d(grasp deformation) under the linear model, (2, 63, 3, 6): shear follows the tool
    material's tangential motion over each marker, depth its normal motion with the opposite sign."""
    local = np.einsum("sba,smai->smbi", PAD_AXES, pad.jacobians())  # d(local motion)/d(delta)
    return np.concatenate([local[..., :2, :], -local[..., 2:, :]], axis=2)


def in_hand_drift(
    t: np.ndarray, measured: np.ndarray, replayed: np.ndarray, pad: PadModel, rest_frames: int
) -> np.ndarray:
    """The in-hand drift rate (6,) (m/s, rad/s) of the recorded tool pose that best explains measured − replayed.

    A rig's recorded pose carries an error that grows over the episode (the tool slips slowly in the hand,
    or the tracker drifts): the replay then drives the pads with a motion B + rate (t − t_rest) that the gel
    never felt, and its residual is −J rate (t − t_rest) (J: `marker_jacobian`), a rigid-motion pattern
    growing in time that no sensor effect has. Least squares, per episode, of the rest-relative fields:
    measured ≈ g replayed − (t − t_rest) J rate, with g a free gain (the calibration's scale is not the
    replay's), 7 unknowns over all frames and markers.
    """
    n = max(1, min(rest_frames, len(t)))
    tau = t - t[:n].mean()
    rel = lambda f: f - f[:n].mean(axis=0)  # noqa: E731
    m, r = rel(measured).reshape(len(t), -1), rel(replayed).reshape(len(t), -1)
    j = marker_jacobian(pad).reshape(-1, 6)
    basis = np.concatenate([r[..., None], -tau[:, None, None] * j[None]], axis=2).reshape(-1, 7)
    sol, *_ = np.linalg.lstsq(basis, m.reshape(-1), rcond=None)
    return sol[1:] / sol[0] if sol[0] > 0 else np.zeros(6)


def remove_drift(delta: np.ndarray, t: np.ndarray, rate: np.ndarray, rest_frames: int) -> np.ndarray:
    """delta (F, 6) less a drift `rate` (6,) accumulated since the rest frames (first order in the rate)."""
    n = max(1, min(rest_frames, len(t)))
    return delta - (t - t[:n].mean())[:, None] * rate[None, :]


def compose(motion: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Grasp deformation (F, 6) after a motion B (F, 6) of the rest grasp A0 (6,): A = B A0."""
    r_b, r_0 = rotvec_to_matrix(motion[:, 3:]), rotvec_to_matrix(rest[3:])
    t = np.einsum("fij,j->fi", r_b, rest[:3]) + motion[:, :3]
    return np.concatenate([t, matrix_to_rotvec(r_b @ r_0)], axis=1)
