"""CPU PointNet++ ops in plain torch, batched over (B, N, 3) tensors.

The sampling and grouping indices depend only on coordinates, so `precompute_indices` can compute all
of them in the data loader (off the training thread); the network computes them itself when they are
not given, through the very same functions, so both paths give identical outputs.

Conventions: indices are int64; "within the radius" means d^2 <= r^2; every index computation runs
without autograd (coordinates are inputs, never learned).
"""

from __future__ import annotations

import numpy as np
import torch

from learning import kernels
from learning.net_config import NetConfig

#: added to squared distances before inverting them in the 3-NN weights (m^2): tiny against any
#: real spacing (1 mm -> 1e-6 m^2), so a destination that coincides with a source takes its value
INTERP_EPS = 1e-12

#: keys of the dict `precompute_indices` returns (and the network accepts)
INDEX_KEYS: tuple[str, ...] = (
    "sa1_idx",  # (B, M1) FPS picks among the N input points
    "sa1_group",  # (B, M1, K1) ball groups, indices into the N input points
    "sa2_idx",  # (B, M2) FPS picks among the M1 SA1 centres
    "sa2_group",  # (B, M2, K2) ball groups, indices into the M1 SA1 centres
    "fp2_idx",  # (B, M1, 3) 3-NN of each SA1 centre among the SA2 centres (FP2: SA2 -> SA1)
    "fp2_w",  # (B, M1, 3) their normalized 1/d^2 weights
    "fp3_idx",  # (B, N, 3) 3-NN of each input point among the SA1 centres (FP3: SA1 -> input)
    "fp3_w",  # (B, N, 3)
)


def index_points(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Gather points (B, N, C) at idx (B, *S) -> (B, *S, C)."""
    b = points.shape[0]
    batch = torch.arange(b, device=points.device).view(b, *([1] * (idx.dim() - 1)))
    return points[batch, idx]


def square_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Squared distances (B, N, M) between a (B, N, C) and b (B, M, C), clamped at 0.

    The expansion |a|^2 + |b|^2 - 2 a.b is one matmul instead of a (B, N, M, C) temporary, with the
    sum added inside it (baddbmm: two fewer passes over the (B, N, M) result, the same values); its
    round-off can go slightly negative, hence the clamp.
    """
    norms = (a * a).sum(-1).unsqueeze(-1) + (b * b).sum(-1).unsqueeze(-2)
    return torch.baddbmm(norms, a, b.transpose(1, 2), alpha=-2.0).clamp_min_(0.0)


@torch.no_grad()
def farthest_point_sample(xyz: torch.Tensor, m: int) -> torch.Tensor:
    """Farthest point sampling (B, N, 3) -> (B, m) indices, starting from index 0 (deterministic).

    On the CPU a compiled loop (learning/kernels.py); off it, torch ops: a loop over the m picks, each
    vectorized over batch and points on the coordinates as three contiguous (B, N) planes (a sum over a
    trailing axis of size 3 cost ten times the rest of the loop). Ties go to the lowest index.
    """
    b, n, _ = xyz.shape
    if m > n:
        raise ValueError(f"farthest_point_sample: cannot pick {m} of {n} points")
    if xyz.device.type == "cpu":  # compiled (learning/kernels.py): the same picks (tests/learning/test_ops.py)
        return torch.from_numpy(kernels.farthest_point_sample(xyz.contiguous().numpy(), m))
    return _farthest_point_sample_tensor(xyz, m)


def _farthest_point_sample_tensor(xyz: torch.Tensor, m: int) -> torch.Tensor:
    """farthest_point_sample in torch ops, for tensors off the CPU."""
    b, n, _ = xyz.shape
    planes = xyz.permute(2, 0, 1).contiguous()  # (3, B, N)
    x, y, z = planes
    batch = torch.arange(b, device=xyz.device)
    out = torch.empty(b, m, dtype=torch.long, device=xyz.device)
    dist = torch.full((b, n), float("inf"), dtype=xyz.dtype, device=xyz.device)
    far = torch.zeros(b, dtype=torch.long, device=xyz.device)
    for i in range(m):
        out[:, i] = far
        # direct differences, not the matmul expansion: exact zero at the picked point itself
        c = planes[:, batch, far].unsqueeze(-1)  # (3, B, 1)
        dx, dy, dz = x - c[0], y - c[1], z - c[2]
        torch.minimum(dist, dx * dx + dy * dy + dz * dz, out=dist)
        far = dist.argmax(-1)
    return out


@torch.no_grad()
def ball_query(radius: float, nsample: int, xyz: torch.Tensor, new_xyz: torch.Tensor) -> torch.Tensor:
    """Groups (B, M, nsample) of indices into xyz (B, N, 3) around the centres new_xyz (B, M, 3).

    Each group holds the first-by-index points with d^2 <= radius^2, padded with the first hit; an
    empty ball (a centre that is not itself a point) falls back to the centre's nearest point.
    """
    if xyz.device.type == "cpu":  # compiled: no (B, M, N) distance matrix to sort, the same groups
        pts = xyz.contiguous().numpy()  # the bound in the points' dtype, as torch compares with a scalar
        return torch.from_numpy(
            kernels.ball_query(
                pts.dtype.type(radius * radius), nsample, pts, new_xyz.contiguous().numpy().astype(pts.dtype)
            )
        )
    return _ball_query_tensor(radius, nsample, xyz, new_xyz)


def _ball_query_tensor(radius: float, nsample: int, xyz: torch.Tensor, new_xyz: torch.Tensor) -> torch.Tensor:
    """ball_query in torch ops, for tensors off the CPU: the kernel's arithmetic (direct differences, so
    a point on the boundary falls on the same side in both)."""
    n = xyz.shape[1]
    c, q = new_xyz.unsqueeze(2), xyz.unsqueeze(1)  # (B, M, 1, 3), (B, 1, N, 3)
    dx, dy, dz = (q[..., i] - c[..., i] for i in range(3))
    d2 = dx * dx + dy * dy + dz * dz  # (B, M, N)
    inside = d2 <= radius * radius
    ar = torch.arange(n, device=xyz.device, dtype=torch.int32)  # int32 keys: a cheaper top-k than int64
    # outside points get the sentinel n, so the k smallest keys are the first k inside points
    key = torch.where(inside, ar, n)
    k = min(nsample, n)
    group = key.topk(k, dim=-1, largest=False, sorted=True).values.long()
    first = group[..., :1]
    first = torch.where(first == n, d2.argmin(-1, keepdim=True), first)
    group = torch.where(group == n, first, group)
    if k < nsample:  # fewer points than samples: pad with the first hit like any short ball
        group = torch.cat([group, first.expand(*group.shape[:-1], nsample - k)], dim=-1)
    return group


@torch.no_grad()
def three_nn(xyz_dst: torch.Tensor, xyz_src: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """3 nearest sources of each destination: indices (B, N, k) and weights (B, N, k), k = min(3, S).

    Weights are 1/(d^2 + eps), normalized to sum 1; d^2 is recomputed from the gathered coordinates
    so that a destination on a source point gets d^2 = 0 exactly (no expansion round-off).
    """
    k = min(3, xyz_src.shape[1])
    idx = square_distance(xyz_dst, xyz_src).topk(k, dim=-1, largest=False, sorted=True).indices
    d2 = ((index_points(xyz_src, idx) - xyz_dst.unsqueeze(2)) ** 2).sum(-1)
    w = 1.0 / (d2 + INTERP_EPS)
    return idx, w / w.sum(-1, keepdim=True)


def three_interpolate(feats_src: torch.Tensor, idx: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Weighted sum of source features (B, S, C) over the neighbours idx/weight (B, N, k) -> (B, N, C)."""
    return (index_points(feats_src, idx) * weight.unsqueeze(-1)).sum(2)


@torch.no_grad()
def compute_indices(xyz: torch.Tensor, config: NetConfig) -> dict[str, torch.Tensor]:
    """All sampling/grouping indices of the network for a batch of clouds xyz (B, N, 3)."""
    s1, s2 = config.sa1, config.sa2
    sa1_idx = farthest_point_sample(xyz, s1.npoint)
    xyz1 = index_points(xyz, sa1_idx)
    sa2_idx = farthest_point_sample(xyz1, s2.npoint)
    xyz2 = index_points(xyz1, sa2_idx)
    fp2_idx, fp2_w = three_nn(xyz1, xyz2)
    fp3_idx, fp3_w = three_nn(xyz, xyz1)
    return {
        "sa1_idx": sa1_idx,
        "sa1_group": ball_query(s1.radius, s1.nsample, xyz, xyz1),
        "sa2_idx": sa2_idx,
        "sa2_group": ball_query(s2.radius, s2.nsample, xyz1, xyz2),
        "fp2_idx": fp2_idx,
        "fp2_w": fp2_w,
        "fp3_idx": fp3_idx,
        "fp3_w": fp3_w,
    }


def precompute_indices(xyz: np.ndarray | torch.Tensor, config: NetConfig) -> dict[str, torch.Tensor]:
    """Indices for one cloud (N, 3) (unbatched outputs, ready for `collate`) or a batch (B, N, 3).

    Coordinates are cast to float32, the network's dtype, so the indices and weights equal the ones
    the network would compute itself.
    """
    t = torch.as_tensor(np.asarray(xyz) if not isinstance(xyz, torch.Tensor) else xyz).to(torch.float32)
    if t.dim() == 2:
        return {k: v[0] for k, v in compute_indices(t.unsqueeze(0), config).items()}
    return compute_indices(t, config)
