"""Heuristic contact probability for real frames (docs/design.md 5.7): candidate band, noise gate, soft labels."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from physics.labels import contact_probability
from physics.pads import PadModel, marker_grid
from physics.pseudo_labels import (
    HeuristicParams,
    candidate_mask,
    contact_signal,
    heuristic_probability,
    noise_thresholds,
    wrench_signal,
    zeroed_tactile_wrench,
)

TABLE_Z = 0.1
SIGMA = 1e-5  # marker noise per component (m)


def noisy_markers(rng: np.random.Generator, frames: int, sigma: float = SIGMA) -> np.ndarray:
    rest = rng.normal(scale=1e-3, size=(1, 2, 63, 3))  # an arbitrary rest field: only changes matter
    return rest + rng.normal(scale=sigma, size=(frames, 2, 63, 3))


def column_points(heights: np.ndarray, frames: int) -> np.ndarray:
    pts = np.stack([np.zeros_like(heights), np.linspace(0, 0.01, len(heights)), TABLE_Z + heights], axis=-1)
    return np.broadcast_to(pts, (frames, *pts.shape)).copy()


def pressed_episode(rng: np.random.Generator, frames: int = 60, onset: int = 30) -> np.ndarray:
    m = noisy_markers(rng, frames)
    m[onset:] += 20 * SIGMA  # a press: every marker moves well beyond the noise
    return m


def test_candidates_are_strictly_below_the_band() -> None:
    heights = np.array([-0.002, 0.0, 0.002, 0.0049, 0.005, 0.0051, 0.02])
    pts = column_points(heights, 2)
    expected = [True, True, True, True, False, False, False]
    np.testing.assert_array_equal(candidate_mask(pts, TABLE_Z, 0.005), [expected] * 2)
    # A per-frame table height shifts the band with it.
    np.testing.assert_array_equal(candidate_mask(pts, np.array([TABLE_Z, TABLE_Z + 0.01]), 0.005)[1], heights < 0.015)
    rng = np.random.default_rng(0)
    prob, in_contact, _ = heuristic_probability(
        pts.repeat(30, axis=0)[:60], TABLE_Z, pressed_episode(rng), np.zeros(60, dtype=int)
    )
    assert in_contact[40:].all()
    np.testing.assert_array_equal(prob[40:] > 0, np.broadcast_to(expected, (20, len(heights))))


def test_labels_are_the_sim_labels_and_decrease_with_height() -> None:
    heights = np.linspace(-0.003, 0.0049, 80)
    rng = np.random.default_rng(1)
    prob, in_contact, _ = heuristic_probability(column_points(heights, 60), TABLE_Z, pressed_episode(rng), np.zeros(60))
    label = prob[in_contact][0]
    np.testing.assert_allclose(label, contact_probability(heights), rtol=1e-12)  # same c(gap) as sim
    assert np.all(label[heights <= 0] == 1.0)
    assert np.all(np.diff(label[heights > 0]) < 0)
    assert label[-1] == pytest.approx(0.5, abs=0.02)  # ~0.5 at the 5 mm band edge


def test_no_contact_frames_give_all_zero_labels() -> None:
    rng = np.random.default_rng(2)
    pts = column_points(np.linspace(-0.002, 0.004, 10), 50)
    still = np.broadcast_to(noisy_markers(rng, 1), (50, 2, 63, 3))  # no change at all
    prob, in_contact, thr = heuristic_probability(pts, TABLE_Z, still, np.zeros(50))
    assert not in_contact.any() and not prob.any() and thr.tolist() == [0.0]
    noise = noisy_markers(rng, 50)
    prob, in_contact, _ = heuristic_probability(pts, TABLE_Z, noise, np.zeros(50), HeuristicParams(noise_k=10.0))
    assert not in_contact.any() and not prob.any()


def test_gate_false_positive_rate_on_pure_noise_is_nominal() -> None:
    rng = np.random.default_rng(3)
    episodes, frames, n_pre, k = 150, 100, 30, 2.0
    markers = np.concatenate([noisy_markers(rng, frames) for _ in range(episodes)])
    episode = np.repeat(np.arange(episodes), frames)
    points = np.zeros((len(episode), 1, 3))
    params = HeuristicParams(noise_frames=n_pre, noise_k=k)
    _, in_contact, thr = heuristic_probability(points, 0.0, markers, episode, params)
    assert thr.shape == (episodes,) and np.all(np.isfinite(thr))
    after = np.tile(np.arange(frames) > n_pre, episodes)  # frames not used for the threshold
    fpr = in_contact[after].mean()
    # Prediction bound for Gaussian noise from n samples: P(t_{n-1} > k / sqrt(1 + 1/n)); nominal 1 - Φ(k).
    expected = stats.t.sf(k / np.sqrt(1 + 1 / n_pre), n_pre - 1)
    nominal = stats.norm.sf(k)
    assert fpr == pytest.approx(expected, abs=0.006)
    assert 0.6 * nominal < fpr < 1.6 * nominal


def test_signal_is_relative_to_each_episodes_first_frame_in_any_frame_order() -> None:
    rng = np.random.default_rng(4)
    a, b = pressed_episode(rng), noisy_markers(rng, 60) + 0.01  # b sits at a different rest field
    episode = np.repeat([7, 3], 60)
    markers = np.concatenate([a, b])
    signal = contact_signal(markers, episode)
    assert signal[0] == 0.0 and signal[60] == 0.0
    assert signal[40] == pytest.approx(np.linalg.norm(a[40] - a[0], axis=-1).mean())
    # Interleaving the two episodes' frames changes nothing (order within an episode is kept).
    perm = np.stack([np.arange(60), np.arange(60, 120)], axis=1).ravel()
    np.testing.assert_allclose(contact_signal(markers[perm], episode[perm]), signal[perm])
    ids, thr = noise_thresholds(signal, episode, 10, 3.0)
    ids2, thr2 = noise_thresholds(signal[perm], episode[perm], 10, 3.0)
    assert ids.tolist() == [3, 7] and ids2.tolist() == [3, 7]
    np.testing.assert_allclose(thr2, thr)
    pre = signal[61:71]  # episode 3's frames 1..10
    assert thr[0] == pytest.approx(pre.mean() + 3.0 * pre.std(ddof=1))


def test_episode_too_short_for_a_threshold_is_never_in_contact() -> None:
    rng = np.random.default_rng(5)
    markers = pressed_episode(rng, frames=2, onset=1)
    _, in_contact, thr = heuristic_probability(np.zeros((2, 1, 3)), 0.0, markers, np.zeros(2))
    assert np.isinf(thr[0]) and not in_contact.any()


def test_spread_forces_carry_a_solved_force_to_its_neighbours_within_the_gap() -> None:
    from physics.pseudo_labels import SpreadConfig, spread_forces

    # a row of points 1 mm apart at heights 0, 1, ..., 7 mm above the table; one solved force on the first
    x = np.arange(8) * 1e-3
    points = np.stack([x, np.zeros(8), x], axis=-1)[None]  # (1, 8, 3)
    height = points[..., 2]
    forces = np.zeros((1, 8, 3))
    forces[0, 0] = [0.1, 0.0, 1.0]
    out = spread_forces(points, height, forces, SpreadConfig(lambda_dist=50.0, d_thresh=-0.005, percentile=100.0))
    mag = np.linalg.norm(out[0], axis=-1)
    assert np.all(mag[:5] > 0) and np.all(mag[5:] == 0)  # 5 mm gap: points at 5, 6, 7 mm carry nothing
    assert np.all(np.diff(mag[:5]) < 0)  # farther and higher points carry less (kernel and depth modulation)
    np.testing.assert_allclose(np.linalg.norm(out[0].sum(axis=0)), np.linalg.norm(forces[0, 0]))  # the net kept
    np.testing.assert_allclose(np.cross(out[0, :5], forces[0, 0]), 0.0, atol=1e-12)  # one contact: its direction
    # a frame with no solved force stays zero
    assert np.all(spread_forces(points, height, np.zeros_like(forces), SpreadConfig(50.0, -0.005, 98.0)) == 0)


def test_pseudo_forces_keep_the_normal_load_the_sim_labels_carry_and_leave_the_friction_out() -> None:
    from scipy.spatial.transform import Rotation

    from physics.pseudo_labels import Block, SpreadConfig, solve_and_spread
    from physics.socp import grasp_matrix
    from physics.socp_problem import SocpConfig

    # three known contacts on the table (z = 0) pushed with friction: shear 0.3-0.5 of the normal load
    rng = np.random.default_rng(0)
    n, idx = 20, [2, 7, 13]
    pts = np.c_[rng.uniform(-0.03, 0.03, (n, 2)), np.zeros(n)]
    prob = np.zeros(n)
    prob[idx] = 1.0
    f_true = np.zeros((n, 3))
    f_true[idx] = [[0.6, 0.2, 2.0], [-0.4, 0.5, 1.5], [0.9, -0.6, 3.0]]
    pose = np.concatenate([[0.01, 0.02, 0.15], Rotation.from_euler("xyz", (0.3, -0.2, 0.5)).as_quat()])
    block = Block(
        points=pts[None],
        normals=np.tile([0.0, 0.0, 1.0], (1, n, 1)),
        prob=prob[None],
        hand_pose=pose[None],
        wrench=(grasp_matrix(pts, pose) @ f_true.ravel())[None],
        solve=np.array([True]),
        height=pts[None, :, 2],
    )
    config = SocpConfig(lam=3e-8)
    full, status, residual, _ = solve_and_spread(block, config, normal_only=False)
    normal, status_n, residual_n, _ = solve_and_spread(block, config)
    np.testing.assert_allclose(full[0].sum(0), f_true.sum(0), rtol=1e-5)  # the SOCP explains shear and all
    assert np.all(normal[..., :2] == 0)  # the label is the table's normal push ...
    np.testing.assert_allclose(normal[0, :, 2], np.maximum(full[0, :, 2], 0))  # ... at the solved points
    np.testing.assert_allclose(normal[0].sum(0)[2], f_true.sum(0)[2], rtol=1e-5)  # ... with the true normal load
    assert status_n[0] == status[0] and residual_n[0] == residual[0]  # the solve itself (its fit, its verdict) kept
    # spread as the sim labels are, the frame's net stays the normal load
    spread = solve_and_spread(block, config, SpreadConfig(50.0, -0.005, 100.0))[0]
    assert np.all(spread[..., :2] == 0)
    np.testing.assert_allclose(spread[0].sum(0)[2], f_true.sum(0)[2], rtol=1e-5)


def test_the_normal_part_is_the_table_normals_push_and_never_a_pull() -> None:
    from physics.pseudo_labels import normal_part

    forces = np.array([[[0.3, -0.2, 1.5], [0.4, 0.1, -0.2], [0.0, 0.0, 0.0]]])  # a push, a pull, nothing
    np.testing.assert_array_equal(normal_part(forces), [[[0.0, 0.0, 1.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]])


def _gates(markers: np.ndarray, pad: PadModel) -> tuple[np.ndarray, np.ndarray]:
    """(in_contact by the marker gate, by the wrench gate) of one episode."""
    episode, points = np.zeros(len(markers)), np.zeros((len(markers), 1, 3))
    by_markers = heuristic_probability(points, 0.0, markers, episode)[1]
    wrench = zeroed_tactile_wrench(markers, np.array([0, len(markers)]), [pad], 1.0)
    by_wrench = heuristic_probability(points, 0.0, markers, episode, signal=wrench_signal(wrench))[1]
    return by_markers, by_wrench


def test_the_wrench_gate_ignores_a_pattern_without_net_load_that_the_marker_gate_calls_contact() -> None:
    """A dilation of both pads' shear field (gel creep, a swelling gel) moves every marker well past the noise but
    carries no net force: the paper's mean-displacement gate calls it contact, the net-force gate does not. A push
    along the pads' shared e2 axis (the table lifting the tool) is contact by both."""
    rng = np.random.default_rng(6)
    pad = PadModel.nominal(k_t=2.0e4, k_n=4.0e4, half_gap=0.01)
    onset, frames = 30, 60
    dilation = noisy_markers(rng, frames)
    grid = marker_grid()  # (63, 2) centred: its sum over a pad is zero
    dilation[onset:, :, :, :2] += 20 * SIGMA * grid / np.abs(grid).max()
    by_markers, by_wrench = _gates(dilation, pad)
    assert by_markers[onset:].all() and not by_wrench[onset:].any()
    net = zeroed_tactile_wrench(dilation, np.array([0, frames]), [pad], 1.0)[onset:, :3]
    assert np.abs(net).max() < 1e-9 + 10 * SIGMA * pad.k_t * np.sqrt(126)  # no more than the noise's sum

    push = noisy_markers(rng, frames)
    push[onset:, :, :, 1] += 2 * SIGMA  # 0.1x the dilation's largest marker move, on every marker alike
    by_markers, by_wrench = _gates(push, pad)
    assert by_wrench[onset:].all()
    force = zeroed_tactile_wrench(push, np.array([0, frames]), [pad], 1.0)[onset:, :3].mean(0)
    lift = 126 * 2 * SIGMA * pad.k_t  # every marker's shear times its stiffness, along G's z
    assert force[2] == pytest.approx(lift, rel=0.05) and np.linalg.norm(force[:2]) < 0.1 * lift
