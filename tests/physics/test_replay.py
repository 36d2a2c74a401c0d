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


def test_in_hand_drift_of_the_recorded_pose_is_recovered_from_the_markers() -> None:
    """A rig whose recorded pose drifts at a constant rate in the hand drives the replay with a motion the
    gel never felt; the fitted rate is that drift (whatever the calibration's scale of the markers), and
    the replay without it matches the measured markers."""
    from physics.pads import PadModel
    from physics.replay import in_hand_drift, remove_drift
    from physics.sensor import FilterConfig, respond
    from physics.sensor_state import SensorState, deformation_loads

    pad = PadModel.from_overall(1450.0, 2.0, 4.0, 3.5, 0.005)
    frames, rest = 90, 5
    t = np.arange(frames) / 30.0
    rng = np.random.default_rng(1)
    ramp = np.clip((t - 0.3) / 0.5, 0.0, 1.0)[:, None]
    true = ramp * np.concatenate([rng.normal(0, 3e-4, 3), rng.normal(0, 0.01, 3)])[None] + np.sin(3 * t)[:, None] * 1e-4
    rate = np.array([1e-4, -5e-5, 2e-5, 3e-3, -2e-3, 5e-3])  # m/s, rad/s: mm and degrees over the episode
    recorded = true + (t - t[:rest].mean())[:, None] * rate
    phase = np.where(t < 0.3, 0, 1).astype(np.int8)

    def markers(delta: np.ndarray) -> np.ndarray:
        loads = deformation_loads(pad, delta, np.gradient(delta, t, axis=0), phase)
        return respond(SensorState.of_episode(t, t, loads, pad, np.random.default_rng(0)), [], FilterConfig.off())

    measured = 0.8 * markers(true)  # the rig's markers at another scale than the model's
    replayed = markers(recorded)
    got = in_hand_drift(t, measured, replayed, pad, rest)
    np.testing.assert_allclose(got, rate, rtol=0.05, atol=1e-3 * np.abs(rate).max())
    fixed = markers(remove_drift(recorded, t, got, rest))
    rel = lambda f: f - f[:rest].mean(axis=0)  # noqa: E731
    before = np.sqrt(np.mean((rel(measured) - 0.8 * rel(replayed)) ** 2))
    after = np.sqrt(np.mean((rel(measured) - 0.8 * rel(fixed)) ** 2))
    assert after < 0.05 * before
