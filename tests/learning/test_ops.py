"""PointNet++ ops against brute-force numpy references."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learning.net_config import NetConfig, SAConfig
from learning.ops import (
    ball_query,
    farthest_point_sample,
    index_points,
    precompute_indices,
    square_distance,
    three_interpolate,
    three_nn,
)


def _fps_reference(x: np.ndarray, m: int) -> np.ndarray:
    picks, dist = [0], np.full(len(x), np.inf)
    for _ in range(m - 1):
        dist = np.minimum(dist, ((x - x[picks[-1]]) ** 2).sum(1))
        picks.append(int(dist.argmax()))
    return np.array(picks)


def test_fps_matches_numpy_reference_and_starts_at_zero() -> None:
    rng = np.random.default_rng(0)
    x = rng.random((3, 200, 3))
    got = farthest_point_sample(torch.from_numpy(x), 40).numpy()
    assert got.dtype == np.int64 and got.shape == (3, 40)
    assert np.all(got[:, 0] == 0)
    for b in range(3):
        np.testing.assert_array_equal(got[b], _fps_reference(x[b], 40))
        assert len(set(got[b])) == 40


def test_fps_rejects_more_picks_than_points() -> None:
    with pytest.raises(ValueError):
        farthest_point_sample(torch.zeros(1, 4, 3), 5)


def test_square_distance_is_brute_force_and_nonnegative() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(2, 30, 3)), rng.normal(size=(2, 20, 3))
    d = square_distance(torch.from_numpy(a), torch.from_numpy(b)).numpy()
    ref = ((a[:, :, None] - b[:, None]) ** 2).sum(-1)
    np.testing.assert_allclose(d, ref, atol=1e-12)
    # a point with itself: round-off of the expansion would go negative without the clamp
    same = torch.full((1, 5, 3), 0.3, dtype=torch.float32) + torch.randn(1, 5, 3) * 1e-4
    assert (square_distance(same, same) >= 0).all()


def test_ball_query_first_by_index_padding_and_empty_ball() -> None:
    xyz = torch.tensor([[[0.0, 0, 0], [5, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.05, 0, 0], [0.3, 0, 0]]])
    centres = torch.tensor([[[0.0, 0, 0], [10.0, 0, 0], [0.3, 0, 0]]])
    g = ball_query(0.15, 4, xyz, centres)[0].tolist()
    assert g[0] == [0, 2, 4, 0]  # within 0.15 of the origin: 0, 2, 4 by index; padded with the first
    assert g[1] == [1, 1, 1, 1]  # empty ball: the nearest point (5, 0, 0)
    assert g[2] == [3, 5, 3, 3]  # 0.2 and 0.3, padded
    # the boundary counts as inside (d^2 <= r^2; exactly representable values)
    edge = torch.tensor([[[0.75, 0, 0], [0.0, 0.5, 0], [0.5, 0, 0]]])
    assert ball_query(0.5, 2, edge, torch.zeros(1, 1, 3))[0, 0].tolist() == [1, 2]


def test_ball_query_matches_brute_force_on_random_clouds() -> None:
    rng = np.random.default_rng(2)
    x = rng.random((2, 100, 3)).astype(np.float32)
    c = x[:, :10] + 0.01
    g = ball_query(0.3, 8, torch.from_numpy(x), torch.from_numpy(c)).numpy()
    for b in range(2):
        for m in range(10):
            inside = np.flatnonzero(((x[b] - c[b, m]) ** 2).sum(1) <= 0.09)
            want = list(inside[:8]) + [inside[0]] * max(0, 8 - len(inside))
            assert list(g[b, m]) == want


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_compiled_index_ops_equal_the_tensor_ops(dtype: torch.dtype) -> None:
    """The CPU kernels (learning/kernels.py) and the torch ops used off the CPU give the same indices,
    on demo-like clouds with duplicated points (ties) and points on a ball's boundary."""
    from learning.ops import _ball_query_tensor, _farthest_point_sample_tensor

    rng = np.random.default_rng(4)
    x = np.c_[rng.uniform(-0.05, 0.05, (6, 300, 2)), rng.uniform(0.0, 0.02, (6, 300, 1))]
    x[:, 100:120] = x[:, 0:20]  # exact duplicates
    x[:, 200] = x[:, 5] + [0.02, 0.0, 0.0]  # on the 0.02 ball of point 5 (up to rounding either way)
    xyz = torch.from_numpy(x).to(dtype)
    picks = farthest_point_sample(xyz, 64)
    assert torch.equal(picks, _farthest_point_sample_tensor(xyz, 64))
    centres = torch.cat([index_points(xyz, picks), xyz[:, :1] + 1.0], dim=1)  # and an empty ball
    for radius, k in ((0.02, 32), (0.04, 64), (0.01, 500)):
        assert torch.equal(ball_query(radius, k, xyz, centres), _ball_query_tensor(radius, k, xyz, centres))


def test_three_nn_interpolation_linear_at_sources_and_weights_sum_to_one() -> None:
    rng = np.random.default_rng(3)
    src = torch.from_numpy(rng.random((2, 50, 3))).float()
    lin = lambda p: p @ torch.tensor([[1.0], [-2.0], [0.5]]) + 0.25  # noqa: E731
    dst = torch.cat([src[:, :20], torch.from_numpy(rng.random((2, 10, 3))).float()], dim=1)
    idx, w = three_nn(dst, src)
    out = three_interpolate(lin(src), idx, w)
    torch.testing.assert_close(out[:, :20], lin(src[:, :20]), rtol=0, atol=1e-6)
    assert idx.shape == (2, 30, 3)
    torch.testing.assert_close(w.sum(-1), torch.ones(2, 30))
    # the neighbours are the 3 nearest, nearest first, weighted by 1/d^2
    d2 = square_distance(dst, src)
    ref = d2.sort(-1).values[..., :3]
    torch.testing.assert_close(torch.gather(d2, 2, idx), ref)
    # weights 1/d^2 from the exact (direct) distances, float64 so the check is tight
    d64 = ((index_points(src.double(), idx) - dst.double().unsqueeze(2)) ** 2).sum(-1)
    far = 1.0 / (d64[:, 20:] + 1e-12)
    torch.testing.assert_close(w[:, 20:].double(), far / far.sum(-1, keepdim=True), rtol=1e-5, atol=1e-6)
    # a constant field is reproduced everywhere
    torch.testing.assert_close(three_interpolate(torch.full((2, 50, 2), 3.0), idx, w), torch.full((2, 30, 2), 3.0))


def test_index_points_gathers_per_batch() -> None:
    pts = torch.arange(24.0).view(2, 4, 3)
    idx = torch.tensor([[[3, 0]], [[1, 1]]])
    out = index_points(pts, idx)
    assert out.shape == (2, 1, 2, 3)
    assert torch.equal(out[1, 0, 0], pts[1, 1]) and torch.equal(out[0, 0, 0], pts[0, 3])


def test_precompute_indices_shapes_and_numpy_input() -> None:
    cfg = NetConfig(sa1=SAConfig(32, 0.2, 8, (8,)), sa2=SAConfig(8, 0.4, 4, (8,)))
    x = np.random.default_rng(4).random((64, 3))
    ix = precompute_indices(x, cfg)
    shapes = {k: tuple(v.shape) for k, v in ix.items()}
    assert shapes == {
        "sa1_idx": (32,),
        "sa1_group": (32, 8),
        "sa2_idx": (8,),
        "sa2_group": (8, 4),
        "fp2_idx": (32, 3),
        "fp2_w": (32, 3),
        "fp3_idx": (64, 3),
        "fp3_w": (64, 3),
    }
    batched = precompute_indices(torch.from_numpy(x).float()[None], cfg)
    assert all(torch.equal(batched[k][0], ix[k]) for k in ix)
