"""The diffusion policy's networks: a PointNet-style encoder over per-point features (as DP3 and GenDP use) and the
conditional 1-D temporal U-Net denoiser of Diffusion Policy (Chi et al. 2023) over the action chunk.

The U-Net follows diffusion_policy's ConditionalUnet1D: residual blocks of two Conv1d-GroupNorm-Mish layers, the
second modulated by FiLM (a per-channel scale and bias) from the conditioning vector (the diffusion step's
sinusoidal embedding, concatenated with the observation features), strided convolutions down and transposed
convolutions up with skip connections. Sizes are parameters; docs/policy.md lists where they depart from the
paper's (smaller by default, to train on two CPU cores).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class PolicyNetConfig:
    point_channels: int  # per-point features besides xyz
    low_dim: int  # per-observation vector (proprioception, the table as measured)
    action_dim: int
    n_obs: int = 3  # T_obs
    horizon: int = 16  # T, the predicted chunk
    encoder_dims: tuple[int, ...] = (64, 128, 256)
    feature_dim: int = 128  # the point encoder's output per observation
    down_dims: tuple[int, ...] = (64, 128, 256)
    kernel: int = 5
    groups: int = 8
    step_embed: int = 64


class PointEncoder(nn.Module):
    """Shared per-point MLP (Linear-LayerNorm-ReLU) → max-pool → projection: DP3's encoder over xyz ‖ channels."""

    def __init__(self, in_dim: int, dims: tuple[int, ...], out_dim: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for d in dims:
            layers += [nn.Linear(in_dim, d), nn.LayerNorm(d), nn.ReLU()]
            in_dim = d
        self.mlp = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Linear(in_dim, out_dim), nn.LayerNorm(out_dim))

    def forward(self, points: torch.Tensor) -> torch.Tensor:  # (B, N, C) -> (B, out)
        return self.head(self.mlp(points).max(dim=-2).values)


class SinusoidalEmbedding(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freq = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device, dtype=torch.float32) / (half - 1))
        arg = t.float()[:, None] * freq[None]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


class _ConvBlock(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, kernel: int, groups: int) -> None:
        super().__init__(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(groups, c_out), nn.Mish())


class ResidualFiLMBlock(nn.Module):
    """Two conv blocks, the first's output scaled and shifted per channel by the condition (FiLM)."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int, groups: int) -> None:
        super().__init__()
        self.first, self.second = _ConvBlock(c_in, c_out, kernel, groups), _ConvBlock(c_out, c_out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, bias = self.film(cond).unsqueeze(-1).chunk(2, dim=1)
        return self.second(scale * self.first(x) + bias) + self.skip(x)


class ConditionalUnet1D(nn.Module):
    """ε-prediction over an action chunk (B, T, A) at diffusion step t given a global condition (B, G)."""

    def __init__(
        self, action_dim: int, cond_dim: int, down_dims: tuple[int, ...], kernel: int, groups: int, step_embed: int
    ) -> None:
        super().__init__()
        self.step = nn.Sequential(
            SinusoidalEmbedding(step_embed),
            nn.Linear(step_embed, 4 * step_embed),
            nn.Mish(),
            nn.Linear(4 * step_embed, step_embed),
        )
        cond = step_embed + cond_dim
        dims = (action_dim, *down_dims)
        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(zip(dims[:-1], dims[1:], strict=True)):
            last = i == len(down_dims) - 1
            self.down.append(
                nn.ModuleList(
                    [
                        ResidualFiLMBlock(a, b, cond, kernel, groups),
                        ResidualFiLMBlock(b, b, cond, kernel, groups),
                        nn.Identity() if last else nn.Conv1d(b, b, 3, stride=2, padding=1),
                    ]
                )
            )
        mid = down_dims[-1]
        self.mid = nn.ModuleList([ResidualFiLMBlock(mid, mid, cond, kernel, groups) for _ in range(2)])
        self.up = nn.ModuleList()
        # every level but the deepest halves the time axis on the way down; each is doubled back on the way up
        for b, a in zip(reversed(down_dims[1:]), reversed(down_dims[:-1]), strict=True):
            self.up.append(
                nn.ModuleList(
                    [
                        ResidualFiLMBlock(2 * b, a, cond, kernel, groups),
                        ResidualFiLMBlock(a, a, cond, kernel, groups),
                        nn.ConvTranspose1d(a, a, 4, stride=2, padding=1),
                    ]
                )
            )
        self.out = nn.Sequential(
            _ConvBlock(down_dims[0], down_dims[0], kernel, groups), nn.Conv1d(down_dims[0], action_dim, 1)
        )

    def forward(self, sample: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        c = torch.cat([self.step(t.expand(sample.shape[0])), cond], dim=-1)
        x = sample.transpose(1, 2)  # (B, A, T): convolve over time
        skips = []
        for res1, res2, down in self.down:
            x = res2(res1(x, c), c)
            skips.append(x)
            x = down(x)
        for res in self.mid:
            x = res(x, c)
        for res1, res2, up in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = up(res2(res1(x, c), c))
        return self.out(x).transpose(1, 2)


class PolicyNet(nn.Module):
    """Observation encoder (per observation: PointNet over the cloud ‖ the low-dim vector) and the denoiser."""

    def __init__(self, cfg: PolicyNetConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = PointEncoder(3 + cfg.point_channels, cfg.encoder_dims, cfg.feature_dim)
        cond = cfg.n_obs * (cfg.feature_dim + cfg.low_dim)
        self.denoiser = ConditionalUnet1D(cfg.action_dim, cond, cfg.down_dims, cfg.kernel, cfg.groups, cfg.step_embed)

    def condition(self, points: torch.Tensor, low_dim: torch.Tensor) -> torch.Tensor:
        """points (B, T_obs, N, 3 + C), low_dim (B, T_obs, D) -> the global condition (B, T_obs (F + D))."""
        b, t = points.shape[:2]
        feat = self.encoder(points.flatten(0, 1)).view(b, t, -1)
        return torch.cat([feat, low_dim], dim=-1).flatten(1)

    def forward(self, noisy: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.denoiser(noisy, t, cond)
