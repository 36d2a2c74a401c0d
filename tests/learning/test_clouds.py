"""Cloud assembly, marker history, environment sampling, augmentations, batching."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learning.clouds import (
    Augment,
    Sample,
    _triangles_reaching,
    augment,
    collate,
    compose_cloud,
    iterate_batches,
    make_sample,
    marker_history,
    sample_environment_points,
    tactile_grid,
    with_indices,
)
from learning.net_config import NetConfig
from schemas.params.train import TrainParams


def _parts(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    return (
        rng.normal(size=(256, 3)),
        rng.normal(size=(512, 3)),
        rng.normal(size=(126, 3)),
        rng.normal(size=(5, 2, 63, 3)),
    )


def test_compose_cloud_layout() -> None:
    tool, env, mk, hist = _parts(np.random.default_rng(0))
    xyz, feats = compose_cloud(tool, env, mk, hist)
    assert xyz.shape == (894, 3) and feats.shape == (894, 16) and xyz.dtype == feats.dtype == np.float32
    np.testing.assert_allclose(xyz, np.concatenate([tool, env, mk]).astype(np.float32))
    assert np.all(feats[:256, 0] == 0) and np.all(feats[256:768, 0] == 1) and np.all(feats[768:, 0] == 2)
    assert not feats[:768, 1:].any()
    for s, pad, m, c in [(0, 0, 0, 0), (4, 1, 62, 2), (2, 1, 10, 1), (3, 0, 40, 2)]:
        assert feats[768 + pad * 63 + m, 1 + 3 * s + c] == np.float32(hist[s, pad, m, c])
    _, masked = compose_cloud(tool, env, mk, None)
    assert not masked[:, 1:].any() and np.array_equal(masked[:, 0], feats[:, 0])
    with pytest.raises(ValueError):
        compose_cloud(tool, env, mk[:100], None)


def test_marker_history_clamps_at_episode_start() -> None:
    markers = np.arange(12, dtype=float)[:, None, None, None] * np.ones((12, 2, 63, 3))
    assert marker_history(markers, 2)[:, 0, 0, 0].tolist() == [0, 0, 0, 1, 2]
    assert marker_history(markers, 11)[:, 0, 0, 0].tolist() == [7, 8, 9, 10, 11]
    assert marker_history(markers, 0).shape == (5, 2, 63, 3)
    with pytest.raises(IndexError):
        marker_history(markers, 12)


def test_tactile_grid_matches_the_marker_indexing() -> None:
    h = np.random.default_rng(1).normal(size=(5, 2, 63, 3))
    g = tactile_grid(h)
    assert g.shape == (2, 15, 7, 9)
    for s, pad, row, col, c in [(0, 0, 0, 0, 0), (4, 1, 6, 8, 2), (1, 0, 3, 5, 1)]:
        assert g[pad, 3 * s + c, row, col] == np.float32(h[s, pad, row * 9 + col, c])


def _plane() -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]])
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def test_environment_points_near_the_tool_and_deterministic() -> None:
    v, f = _plane()
    c = np.array([0.1, 0.2, 0.03])
    a = sample_environment_points(v, f, c, np.random.default_rng(5))
    b = sample_environment_points(v, f, c, np.random.default_rng(5))
    other = sample_environment_points(v, f, c, np.random.default_rng(6))
    assert a.shape == (512, 3) and np.array_equal(a, b) and not np.array_equal(a, other)
    assert np.all(np.abs(a[:, 2]) < 1e-7) and np.all(np.linalg.norm(a - c, axis=1) <= 0.1 + 1e-6)
    # uniform on the disc of radius sqrt(0.1^2 - 0.03^2) under the centre
    rd = np.sqrt(0.1**2 - 0.03**2)
    np.testing.assert_allclose(a[:, :2].mean(0), c[:2], atol=0.01)
    assert abs(np.mean(np.sum((a[:, :2] - c[:2]) ** 2, 1)) - rd**2 / 2) < 0.1 * rd**2 / 2
    # far above the surface: the ball grows to reach it
    far = sample_environment_points(v, f, np.array([0.0, 0.0, 0.3]), np.random.default_rng(0), n=64)
    assert far.shape == (64, 3) and np.all(np.linalg.norm(far - [0, 0, 0.3], axis=1) <= 0.35 + 1e-6)


def test_split_triangles_cover_the_ball_and_keep_draws_uniform() -> None:
    """The quarters kept for sampling cover the surface inside the ball (so no part of it loses its
    draws), and the draws stay uniform there: on a plane the distance from the disc's centre follows
    P(rho <= x) = x^2 / R^2 (Kolmogorov-Smirnov)."""
    # the unit square as a fan around an off-centre vertex under the ball: triangles (and so their
    # quarters) of different areas, which only area weighting draws evenly
    v = np.array([[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0], [0.43, 0.05, 0.0]])
    f = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    c = np.array([0.4, 0.0, 0.04])
    kept = _triangles_reaching(v[f], c, 0.1)
    assert np.linalg.norm(kept - np.roll(kept, 1, axis=1), axis=2).max() <= 0.1
    rd = np.sqrt(0.1**2 - 0.04**2)
    rng = np.random.default_rng(1)
    ang, rho = rng.uniform(0, 2 * np.pi, 4000), rd * np.sqrt(rng.random(4000))
    q = c[:2] + np.stack([rho * np.cos(ang), rho * np.sin(ang)], 1)
    a, b, e = kept[:, 0, :2], kept[:, 1, :2], kept[:, 2, :2]
    m = np.stack([b - a, e - a], axis=2)  # (K, 2, 2): barycentric coordinates of q in every quarter
    uv = np.linalg.solve(m[None], (q[:, None] - a[None])[..., None])[..., 0]
    inside = (uv >= -1e-9).all(2) & (uv.sum(2) <= 1 + 1e-9)
    assert inside.any(1).all()
    pts = sample_environment_points(v, f, c, np.random.default_rng(2), n=4000)
    r = np.sort(np.linalg.norm(pts[:, :2] - c[:2], axis=1))
    ks = np.abs(r**2 / rd**2 - np.arange(1, len(r) + 1) / len(r)).max()
    assert ks < 1.63 / np.sqrt(len(r))  # the 1 % critical value


def _sample(rng: np.random.Generator) -> Sample:
    xyz, feats = compose_cloud(*_parts(rng))
    return Sample(xyz, feats, rng.random(256).astype(np.float32), rng.normal(size=(256, 3)).astype(np.float32))


def test_rotation_turns_forces_with_the_points() -> None:
    s = _sample(np.random.default_rng(2))
    out = augment(
        s, Augment(translation=0.1, rotation_deg=30.0, jitter=0.0, tactile_noise=0.0), np.random.default_rng(3)
    )
    # a force's dot product with any point offset is invariant under the common rigid motion
    off, off2 = s.xyz[10] - s.xyz[500], out.xyz[10] - out.xyz[500]
    np.testing.assert_allclose(s.force @ off, out.force @ off2, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(out.force, axis=1), np.linalg.norm(s.force, axis=1), rtol=1e-5)
    assert not np.allclose(out.force, s.force)
    np.testing.assert_allclose(out.force[:, 2], s.force[:, 2], atol=1e-6)  # about z: z components unchanged
    # pairwise distances preserved (rigid)
    np.testing.assert_allclose(np.linalg.norm(off2), np.linalg.norm(off), rtol=1e-5)
    assert np.array_equal(out.feats, s.feats)


def test_translation_moves_all_points_alike_and_keeps_forces() -> None:
    s = _sample(np.random.default_rng(4))
    for seed in range(20):
        out = augment(s, Augment(0.05, 0.0, 0.0, 0.0), np.random.default_rng(seed))
        shift = out.xyz - s.xyz
        np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape), atol=1e-6)
        assert np.all(np.abs(shift[0]) <= 0.05 + 1e-6)
        assert np.array_equal(out.force, s.force)


def test_jitter_sigma_and_tactile_noise_only_on_tactile_history() -> None:
    s = _sample(np.random.default_rng(5))
    out = augment(s, Augment(0.0, 0.0, 0.01, 0.001), np.random.default_rng(6))
    d = (out.xyz - s.xyz).astype(np.float64)
    assert abs(d.std() - 0.01) < 0.0005 and abs(d.mean()) < 0.0005
    fd = out.feats - s.feats
    assert not fd[:768].any() and not fd[:, 0].any()
    assert abs(fd[768:, 1:].std() - 0.001) < 0.0001
    # masked tactile features stay masked; same rng -> same augmentation
    masked = Sample(s.xyz, compose_cloud(*_parts(np.random.default_rng(5))[:3], None)[1])
    assert not augment(masked, Augment(), np.random.default_rng(0)).feats[:, 1:].any()
    a = augment(s, Augment(), np.random.default_rng(9))
    b = augment(s, Augment(), np.random.default_rng(9))
    assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.force, b.force) and np.array_equal(a.feats, b.feats)


def test_the_augmentation_defaults_are_the_train_params() -> None:
    p = TrainParams()
    assert Augment() == Augment.for_stage(p, p.sim) == Augment(0.1, 30.0, 0.001, 0.001)
    assert Augment.for_stage(p, p.real) == Augment(0.05, 15.0, 0.001, 0.001)


def test_collate_stacks_samples_and_indices() -> None:
    cfg = NetConfig()
    rng = np.random.default_rng(7)
    samples = [with_indices(_sample(rng), cfg) for _ in range(3)]
    b = collate(samples)
    assert b.size == 3 and b.xyz.shape == (3, 894, 3) and b.prob.shape == (3, 256) and b.force.shape == (3, 256, 3)
    assert b.tactile is None and b.indices is not None and b.indices["sa1_group"].shape == (3, 512, 32)
    assert torch.equal(b.indices["fp3_idx"][1], samples[1].indices["fp3_idx"])
    assert collate([Sample(s.xyz, s.feats) for s in samples]).prob is None
    sizes = [x.size for x in iterate_batches(samples, 2, np.random.default_rng(0))]
    assert sizes == [2, 1]


def test_make_sample_tactile_modes() -> None:
    tool, env, mk, hist = _parts(np.random.default_rng(8))
    cloud = make_sample(tool, env, mk, hist, np.zeros(256), np.zeros((256, 3)))
    none = make_sample(tool, env, mk, hist, tactile="none")
    grid = make_sample(tool, env, mk, hist, tactile="grid")
    assert cloud.feats[768:, 1:].any() and cloud.grid is None and cloud.prob.dtype == np.float32
    assert not none.feats[:, 1:].any() and none.grid is None and none.prob is None
    assert not grid.feats[:, 1:].any() and np.array_equal(grid.grid, tactile_grid(hist))
    assert np.array_equal(cloud.xyz, none.xyz) and np.array_equal(cloud.feats[:, 0], grid.feats[:, 0])
    with pytest.raises(ValueError):
        make_sample(tool, env, mk, hist, tactile="2d")
