"""The contact-field network: PointNet++ SSG encoder-decoder with two per-point heads (paper appendix).

    input (B, N=894, 3 + C_in=16)
    SA1  512 centres, r 0.02 m, 32 samples, MLP [32, 32, 64]      (relative xyz ++ input features)
    SA2  128 centres, r 0.04 m, 64 samples, MLP [64, 64, 128]     (relative xyz ++ SA1 features)
    SA3  global, MLP [128, 128, 256]                              (absolute xyz ++ SA2 features, max-pool)
    [tactile-2d: CNN embedding of the two 7x9 marker grids concatenated to the global feature]
    FP1  SA3 -> SA2, MLP [256, 256]       (global feature broadcast ++ SA2 skip)
    FP2  FP1 -> SA1, MLP [256, 128]       (3-NN interpolation ++ SA1 skip)
    FP3  FP2 -> all N points, [128, 128, 128]  (3-NN interpolation ++ input-feature skip)
    heads  prob [64, 32, 1] + sigmoid,  force [64, 32, 3] (no activation)

Shared MLPs are per-point Linear + BatchNorm + ReLU on channels-last tensors (1x1 convolutions in the
usual layout); the last layer of each head is a bare Linear.
The network predicts on all N points; the first `n_tool` (256) are the tool points the labels live on.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from learning.net_config import N_TOOL, PADS, NetConfig, SAConfig
from learning.ops import compute_indices, index_points, three_interpolate

#: the force head's last layer starts at this fraction of torch's default init (near the all-zero force)
FORCE_INIT_SCALE = 0.01


class SharedMLP(nn.Module):
    """Per-point Linear + BatchNorm + ReLU stack on channels-last tensors (..., C).

    The same maths as the usual 1x1 convolutions over (B, C, ...), laid out as one (points, C) matrix:
    on the CPU that turns every layer into a single GEMM and a channels-last BatchNorm, 1.4x faster
    per training step than Conv2d on (B, C, K, M) (bench `train`, docs/decisions.md).
    """

    def __init__(self, c_in: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for w in widths:
            layers += [nn.Linear(c_in, w, bias=False), nn.BatchNorm1d(w), nn.ReLU(inplace=True)]
            c_in = w
        self.layers = nn.Sequential(*layers)
        self.out_channels = c_in

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        lead = x.shape[:-1]
        return self.layers(x.reshape(-1, x.shape[-1])).view(*lead, self.out_channels)


class Head(nn.Module):
    """Per-point head: shared MLP on all but the last width, then a bare Linear (raw outputs)."""

    def __init__(self, c_in: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.mlp = SharedMLP(c_in, widths[:-1])
        self.out = nn.Linear(self.mlp.out_channels, widths[-1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.mlp(x))


def max_pool(x: torch.Tensor, dim: int) -> torch.Tensor:
    """Max over `dim`. `max` rather than `amax`: the same values, and its backward scatters into the
    arg-max instead of comparing the whole input with the result (3x faster backward on SA1's groups);
    the gradient to a group's duplicated points then goes to one copy, not split among them, which
    sums to the same weight gradients."""
    return x.max(dim=dim).values


class SetAbstraction(nn.Module):
    """SSG set abstraction on given centres and groups: relative xyz ++ features -> MLP -> max-pool."""

    def __init__(self, cfg: SAConfig, c_in: int, normalize_xyz: bool) -> None:
        super().__init__()
        self.scale = 1.0 / cfg.radius if normalize_xyz else 1.0
        self.mlp = SharedMLP(c_in + 3, cfg.mlp)

    def forward(
        self, xyz: torch.Tensor, feats: torch.Tensor, idx: torch.Tensor, group: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        new_xyz = index_points(xyz, idx)  # (B, M, 3)
        rel = (index_points(xyz, group) - new_xyz.unsqueeze(2)) * self.scale  # (B, M, K, 3)
        x = torch.cat([rel, index_points(feats, group)], dim=-1)  # (B, M, K, 3 + C)
        return new_xyz, max_pool(self.mlp(x), 2)  # (B, M, C')


class GlobalAbstraction(nn.Module):
    """SA3: all points as one group around the origin (absolute xyz ++ features), max-pooled."""

    def __init__(self, c_in: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.mlp = SharedMLP(c_in + 3, widths)

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor) -> torch.Tensor:
        return max_pool(self.mlp(torch.cat([xyz, feats], dim=-1)), 1)  # (B, C')


class FeaturePropagation(nn.Module):
    """Interpolated coarse features ++ skip features of the fine level -> shared MLP."""

    def __init__(self, c_in: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.mlp = SharedMLP(c_in, widths)

    def forward(self, interpolated: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat([interpolated, skip], dim=-1))  # (B, N_fine, C')


class TactileGridEncoder(nn.Module):
    """tactile-2d variant: a small CNN shared by the two pads over their 7x9 grids (history channels)."""

    def __init__(self, c_in: int, widths: tuple[int, ...], embed: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = c_in
        for w in widths:
            layers += [nn.Conv2d(c, w, 3, padding=1, bias=False), nn.BatchNorm2d(w), nn.ReLU(inplace=True)]
            c = w
        self.cnn = nn.Sequential(*layers)
        self.proj = nn.Sequential(nn.Linear(PADS * c, embed), nn.ReLU(inplace=True))

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        """grid (B, 2, C, 7, 9) -> embedding (B, embed)."""
        b = grid.shape[0]
        x = self.cnn(grid.flatten(0, 1)).amax(dim=(-2, -1))  # (B * 2, C')
        return self.proj(x.view(b, -1))


class ContactFieldNet(nn.Module):
    """PointNet++ contact-field network; `forward` -> (prob (B, N), force (B, N, 3))."""

    def __init__(self, config: NetConfig | None = None) -> None:
        super().__init__()
        cfg = self.config = config or NetConfig()
        c1, c2, c3 = cfg.sa1.mlp[-1], cfg.sa2.mlp[-1], cfg.sa3_mlp[-1]
        self.sa1 = SetAbstraction(cfg.sa1, cfg.in_channels, cfg.normalize_xyz)
        self.sa2 = SetAbstraction(cfg.sa2, c1, cfg.normalize_xyz)
        self.sa3 = GlobalAbstraction(c2, cfg.sa3_mlp)
        self.tactile = (
            TactileGridEncoder(cfg.tactile_channels, cfg.tactile_cnn, cfg.tactile_embed) if cfg.tactile_2d else None
        )
        g = c3 + (cfg.tactile_embed if cfg.tactile_2d else 0)
        self.fp1 = FeaturePropagation(g + c2, cfg.fp1_mlp)
        self.fp2 = FeaturePropagation(cfg.fp1_mlp[-1] + c1, cfg.fp2_mlp)
        self.fp3 = FeaturePropagation(cfg.fp2_mlp[-1] + cfg.in_channels, cfg.fp3_mlp)
        self.prob_head = Head(cfg.fp3_mlp[-1], cfg.prob_head)
        self.force_head = Head(cfg.fp3_mlp[-1], cfg.force_head)
        # start from the trivial baselines: the prior contact rate, and zero force (most points carry
        # none; a random force head starts far above the all-zero prediction's error and, in a short
        # run, never comes down: force nMSE 6-10 against 1 for zero, measured in docs/decisions.md)
        self.set_prior(cfg.prob_prior)
        with torch.no_grad():  # near zero, not zero: the cosine loss's gradient grows as 1 / |f_pred|
            self.force_head.out.weight.mul_(FORCE_INIT_SCALE)
        nn.init.zeros_(self.force_head.out.bias)

    def set_prior(self, prob: float) -> None:
        """Start the probability head at `prob` on every point (its last bias at logit(prob))."""
        if not 0.0 < prob < 1.0:
            raise ValueError(f"prior probability must lie in (0, 1), got {prob}")
        nn.init.constant_(self.prob_head.out.bias, math.log(prob / (1.0 - prob)))

    def forward_raw(
        self,
        xyz: torch.Tensor,
        feats: torch.Tensor,
        indices: dict[str, torch.Tensor] | None = None,
        tactile: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Contact logits (B, N) and forces (B, N, 3); the losses work on logits for stability.

        indices: the dict of `ops.precompute_indices` (batched), or None to compute it here.
        tactile: (B, 2, C, 7, 9) marker grids, required by the tactile-2d variant only.
        """
        ix = indices if indices is not None else compute_indices(xyz, self.config)
        xyz1, f1 = self.sa1(xyz, feats, ix["sa1_idx"], ix["sa1_group"])
        xyz2, f2 = self.sa2(xyz1, f1, ix["sa2_idx"], ix["sa2_group"])
        g = self.sa3(xyz2, f2)  # (B, C3)
        if self.tactile is not None:
            if tactile is None:
                raise ValueError("the tactile-2d network needs the marker grids (tactile=...)")
            g = torch.cat([g, self.tactile(tactile)], dim=-1)
        u2 = self.fp1(g.unsqueeze(1).expand(-1, xyz2.shape[1], -1), f2)  # one source: broadcast
        u1 = self.fp2(three_interpolate(u2, ix["fp2_idx"], ix["fp2_w"]), f1)
        u0 = self.fp3(three_interpolate(u1, ix["fp3_idx"], ix["fp3_w"]), feats)  # (B, N, C)
        return self.prob_head(u0).squeeze(-1), self.force_head(u0)

    def forward(
        self,
        xyz: torch.Tensor,
        feats: torch.Tensor,
        indices: dict[str, torch.Tensor] | None = None,
        tactile: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Contact probability (B, N) in [0, 1] and force (B, N, 3) on every input point."""
        logits, force = self.forward_raw(xyz, feats, indices, tactile)
        return torch.sigmoid(logits), force


def tool_points(x: torch.Tensor, n_tool: int = N_TOOL) -> torch.Tensor:
    """The tool-point slice (the first n_tool points) of a per-point output (B, N, ...)."""
    return x[:, :n_tool]


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
