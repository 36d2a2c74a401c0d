"""Replay recovers the in-hand displacement that generated the measured poses."""

from __future__ import annotations

import numpy as np

from physics.replay import in_hand_delta, phases_from_signal
from physics.rotations import matrix_to_quat, rotvec_to_matrix


def _pose(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    return np.concatenate([pos, matrix_to_quat(rot)], axis=-1)


def test_delta_of_poses_built_from_a_known_delta() -> None:
    rng = np.random.default_rng(0)
    frames = 40
    hand_r = rotvec_to_matrix(rng.normal(0, 0.5, (frames, 3)))
    hand_p = rng.normal(0, 0.1, (frames, 3))
    rest_r, rest_p = rotvec_to_matrix(np.array([0.1, -0.2, 0.3])), np.array([0.0, 0.0, -0.05])
    delta = np.zeros((frames, 6))
    delta[10:, :3] = rng.normal(0, 1e-3, (frames - 10, 3))
    delta[10:, 3:] = rng.normal(0, 0.02, (frames - 10, 3))
    # tool in G = B A0 with B = (R(delta_r), delta_t); tool in W = hand * that
    b_r = rotvec_to_matrix(delta[:, 3:])
    a_r = b_r @ rest_r
    a_p = np.einsum("fij,j->fi", b_r, rest_p) + delta[:, :3]
    tool_r = hand_r @ a_r
    tool_p = hand_p + np.einsum("fij,fj->fi", hand_r, a_p)
    got = in_hand_delta(_pose(hand_r, hand_p), _pose(tool_r, tool_p), rest_frames=10)
    np.testing.assert_allclose(got, delta, atol=1e-9)


def test_phases_from_the_contact_gate() -> None:
    gate = np.array([0, 0, 1, 0, 1, 1, 0, 0], dtype=bool)
    assert phases_from_signal(gate).tolist() == [0, 0, 1, 1, 1, 1, 2, 2]
    assert phases_from_signal(np.zeros(3, dtype=bool)).tolist() == [0, 0, 0]
