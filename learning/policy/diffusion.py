"""The diffusion policy: DDPM training and DDIM sampling of an action chunk with the schedulers of `diffusers`,
AdamW with diffusers' cosine-with-warm-up schedule and diffusers' EMAModel (the paper's appendix table).

Observations and actions are min-max normalised to [-1, 1] (learning.policy.normalizer); the normalisers are
saved with the weights, so a saved policy takes raw observations and returns raw actions. docs/policy.md
states how diffusers' schedulers and EMAModel behave and where this departs from diffusion_policy / DP3.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from diffusers import DDIMScheduler, DDPMScheduler
from diffusers.optimization import get_scheduler
from diffusers.training_utils import EMAModel
from torch.nn import functional as F

from learning.policy.network import PolicyNet, PolicyNetConfig
from learning.policy.normalizer import MinMaxNormalizer
from learning.train import load_checkpoint, save_checkpoint
from schemas.params.policy import DiffusionParams

_D = DiffusionParams()


@dataclass(frozen=True)
class DiffusionConfig:
    """The noise schedule and the optimisation (defaults: schemas/params/policy.py DiffusionParams)."""

    train_timesteps: int = _D.train_timesteps
    inference_steps: int = _D.inference_steps
    beta_schedule: str = _D.beta_schedule
    prediction_type: str = _D.prediction_type
    steps: int = _D.steps
    batch: int = _D.batch
    lr: float = _D.lr
    weight_decay: float = _D.weight_decay
    warmup_steps: int = _D.warmup_steps
    ema_power: float = _D.ema_power
    ema_max_decay: float = _D.ema_max_decay


@dataclass(frozen=True, eq=False)
class PolicyData:
    """Training samples, raw: actions (S, T, A); points (S, T_obs, N, 3 + C) and low_dim (S, T_obs, D), or, with
    `obs_index` (S, T_obs), one row per step (F, N, 3 + C), (F, D) that the samples index (no copy per window)."""

    points: np.ndarray
    low_dim: np.ndarray
    actions: np.ndarray
    obs_index: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.actions)

    def batch(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows = idx if self.obs_index is None else self.obs_index[idx]
        return self.points[rows], self.low_dim[rows], self.actions[idx]


@dataclass(frozen=True, eq=False)
class Normalizers:
    points: MinMaxNormalizer
    low_dim: MinMaxNormalizer
    actions: MinMaxNormalizer

    @classmethod
    def fit(cls, data: PolicyData) -> Normalizers:
        return cls(
            MinMaxNormalizer.fit(data.points), MinMaxNormalizer.fit(data.low_dim), MinMaxNormalizer.fit(data.actions)
        )

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k).to_dict() for k in ("points", "low_dim", "actions")}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Normalizers:
        return cls(*(MinMaxNormalizer.from_dict(d[k]) for k in ("points", "low_dim", "actions")))


def noise_scheduler(cfg: DiffusionConfig) -> DDPMScheduler:
    """Training: diffusion_policy's DDPM settings (squared-cosine betas, ε-prediction, samples clipped to [-1, 1])."""
    return DDPMScheduler(
        num_train_timesteps=cfg.train_timesteps,
        beta_schedule=cfg.beta_schedule,
        clip_sample=True,
        prediction_type=cfg.prediction_type,
    )


def sampling_scheduler(cfg: DiffusionConfig) -> DDIMScheduler:
    """Inference: DDIM over the same betas (set_alpha_to_one: the last step lands on the clean sample)."""
    return DDIMScheduler(
        num_train_timesteps=cfg.train_timesteps,
        beta_schedule=cfg.beta_schedule,
        clip_sample=True,
        prediction_type=cfg.prediction_type,
        set_alpha_to_one=True,
        steps_offset=0,
    )


class DiffusionPolicy:
    """A PolicyNet with its normalisers and schedules: `loss` for training, `sample` for acting."""

    def __init__(self, net: PolicyNet, cfg: DiffusionConfig, norms: Normalizers, device: str = "cpu") -> None:
        self.net, self.cfg, self.norms, self.device = net.to(device), cfg, norms, device
        self.train_sched, self.sample_sched = noise_scheduler(cfg), sampling_scheduler(cfg)

    def _tensors(self, points: np.ndarray, low_dim: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        p = torch.as_tensor(self.norms.points.normalize(points), dtype=torch.float32, device=self.device)
        d = torch.as_tensor(self.norms.low_dim.normalize(low_dim), dtype=torch.float32, device=self.device)
        return p, d

    def loss(self, points: np.ndarray, low_dim: np.ndarray, actions: np.ndarray, g: torch.Generator) -> torch.Tensor:
        """The DDPM loss of a batch of raw samples: the predicted noise (or clean chunk) against the drawn one
        (noise and steps drawn from `g`, on the CPU)."""
        p, d = self._tensors(points, low_dim)
        x0 = torch.as_tensor(self.norms.actions.normalize(actions), dtype=torch.float32, device=self.device)
        noise = torch.randn(x0.shape, generator=g).to(self.device)
        t = torch.randint(0, self.cfg.train_timesteps, (len(x0),), generator=g).to(self.device)
        noisy = self.train_sched.add_noise(x0, noise, t)
        target = noise if self.cfg.prediction_type == "epsilon" else x0
        return F.mse_loss(self.net(noisy, t, self.net.condition(p, d)), target)

    @torch.no_grad()
    def sample(self, points: np.ndarray, low_dim: np.ndarray, g: torch.Generator) -> np.ndarray:
        """Raw action chunks (B, T, A) for raw observations (B, T_obs, ...), denoised by DDIM (η = 0) from noise
        drawn from `g`: the same generator state gives the same chunk."""
        self.net.eval()
        p, d = self._tensors(points, low_dim)
        cond = self.net.condition(p, d)
        c = self.net.cfg
        x = torch.randn((len(p), c.horizon, c.action_dim), generator=g).to(self.device)
        self.sample_sched.set_timesteps(self.cfg.inference_steps)
        for t in self.sample_sched.timesteps:
            eps = self.net(x, t.to(self.device).reshape(1), cond)
            x = self.sample_sched.step(eps, t, x, eta=0.0).prev_sample
        return np.asarray(self.norms.actions.unnormalize(x.cpu().double().numpy()))


def _batches(n: int, batch: int, g: torch.Generator) -> Iterator[np.ndarray]:
    while True:  # epochs of shuffled indices, as long as the caller asks
        perm = torch.randperm(n, generator=g).numpy()
        for i in range(0, n - batch + 1 if n >= batch else 1, batch):
            yield perm[i : i + batch]


def train_policy(
    net_cfg: PolicyNetConfig, cfg: DiffusionConfig, data: PolicyData, seed: int, device: str = "cpu"
) -> tuple[DiffusionPolicy, list[float]]:
    """Train from scratch; returns the EMA policy (the one to act with, as diffusion_policy evaluates) and the
    per-step losses. Deterministic for a seed on the CPU."""
    torch.manual_seed(seed)  # the weights' initialisation
    net = PolicyNet(net_cfg)
    norms = Normalizers.fit(data)
    policy = DiffusionPolicy(net, cfg, norms, device)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = get_scheduler("cosine", optimizer=opt, num_warmup_steps=cfg.warmup_steps, num_training_steps=cfg.steps)
    # diffusers' EMAModel with warm-up: decay = 1 - (1 + step / inv_gamma) ** -power, capped at decay
    ema = EMAModel(net.parameters(), decay=cfg.ema_max_decay, use_ema_warmup=True, inv_gamma=1.0, power=cfg.ema_power)
    g = torch.Generator().manual_seed(seed)
    losses = []
    batches = _batches(len(data), min(cfg.batch, len(data)), g)
    net.train()
    for _ in range(cfg.steps):
        loss = policy.loss(*data.batch(next(batches)), g)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        ema.step(net.parameters())
        losses.append(float(loss.detach()))
    averaged = copy.deepcopy(net)
    ema.copy_to(averaged.parameters())
    return DiffusionPolicy(averaged, cfg, norms, device), losses


def save_policy(policy: DiffusionPolicy, directory: Path, extra: dict[str, Any]) -> None:
    """weights.pt (the EMA weights, a state_dict) and config.json (network, schedule, normalisers, `extra`)."""
    directory.mkdir(parents=True, exist_ok=True)
    save_checkpoint(policy.net.cpu(), directory / "weights.pt")
    policy.net.to(policy.device)
    doc = {
        "net": asdict(policy.net.cfg),
        "diffusion": asdict(policy.cfg),
        "normalizers": policy.norms.to_dict(),
        **extra,
    }
    (directory / "config.json").write_text(json.dumps(doc, indent=1, sort_keys=True))


def load_policy(directory: Path, device: str = "cpu") -> tuple[DiffusionPolicy, dict[str, Any]]:
    doc = json.loads((directory / "config.json").read_text())
    net_cfg = PolicyNetConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc["net"].items()})
    net = PolicyNet(net_cfg)
    load_checkpoint(directory / "weights.pt", net)
    return DiffusionPolicy(
        net, DiffusionConfig(**doc["diffusion"]), Normalizers.from_dict(doc["normalizers"]), device
    ), doc
