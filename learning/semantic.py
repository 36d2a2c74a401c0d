"""The semantic field: PointNet++ part segmentation of tool clouds, its training, prediction and mIoU.

The network is the contact-field network's encoder-decoder (learning.pointnet2's blocks, narrower, for a
256-point tool cloud alone) with one head of K logits, K the union of the categories' parts; the logits of
the parts a point's category does not have are -inf, so its probabilities there are exactly 0 and the
cross-entropy only ever compares a category's own parts.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from learning.net_config import NetConfig, SAConfig
from learning.ops import compute_indices, three_interpolate
from learning.pointnet2 import FeaturePropagation, GlobalAbstraction, Head, SetAbstraction
from learning.semantic_data import FeatureSource, ScanAugment, augment_scan
from learning.train import deterministic_mode, load_checkpoint
from schemas.params.semantic import SemanticParams

_D = SemanticParams()

#: sized for a 256-point cloud of a 5-20 cm tool: 128 then 32 centres, 2 and 5 cm balls (fewer centres for a
#: smaller cloud: `seg_net`); at least MIN_POINTS points, the tools' own minimum
SEG_NET = NetConfig(
    in_channels=3,
    sa1=SAConfig(128, 0.02, 16, (32, 32, 64)),
    sa2=SAConfig(32, 0.05, 16, (64, 64, 128)),
    sa3_mlp=(128, 256),
    fp1_mlp=(256, 128),
    fp2_mlp=(128, 128),
    fp3_mlp=(128, 64),
)


def seg_net(in_channels: int, n_points: int, net: NetConfig = SEG_NET) -> NetConfig:
    """`net` for clouds of n_points with in_channels features: at most n_points, then a quarter of SA1's, centres."""
    sa1 = dataclasses.replace(net.sa1, npoint=min(net.sa1.npoint, n_points))
    sa2 = dataclasses.replace(net.sa2, npoint=min(net.sa2.npoint, max(1, sa1.npoint // 4)))
    return dataclasses.replace(net, in_channels=in_channels, sa1=sa1, sa2=sa2)


#: the fewest points a cloud may have (tools.points' lower bound): SA2 then has the 3 centres 3-NN needs
MIN_POINTS = 16
#: clouds per forward when predicting
PREDICT_CHUNK = 32


@dataclass(frozen=True)
class SegConfig:
    """Training schedule; the defaults are params section `semantic`'s."""

    steps: int = _D.steps
    batch: int = _D.batch
    lr: float = _D.lr
    weight_decay: float = _D.weight_decay


@dataclass(frozen=True)
class ToolClouds:
    """Tool clouds in their own frames: points, normals (T, N, 3), category (T,), part labels (T, N) where
    known, and the user's per-point features (T, N, C) where the feature source takes them."""

    points: np.ndarray
    normals: np.ndarray
    category: np.ndarray
    part: np.ndarray | None = None
    given: np.ndarray | None = None


class PartSegNet(nn.Module):
    """PointNet++ SSG segmentation: `forward(xyz, feats, allowed)` -> masked part logits (B, N, K)."""

    def __init__(self, in_channels: int, n_parts: int, net: NetConfig = SEG_NET) -> None:
        super().__init__()
        cfg = self.config = dataclasses.replace(net, in_channels=in_channels)
        c1, c2, c3 = cfg.sa1.mlp[-1], cfg.sa2.mlp[-1], cfg.sa3_mlp[-1]
        self.sa1 = SetAbstraction(cfg.sa1, in_channels, cfg.normalize_xyz)
        self.sa2 = SetAbstraction(cfg.sa2, c1, cfg.normalize_xyz)
        self.sa3 = GlobalAbstraction(c2, cfg.sa3_mlp)
        self.fp1 = FeaturePropagation(c3 + c2, cfg.fp1_mlp)
        self.fp2 = FeaturePropagation(cfg.fp1_mlp[-1] + c1, cfg.fp2_mlp)
        self.fp3 = FeaturePropagation(cfg.fp2_mlp[-1] + in_channels, cfg.fp3_mlp)
        self.head = Head(cfg.fp3_mlp[-1], (n_parts,))

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor, allowed: torch.Tensor) -> torch.Tensor:
        """xyz (B, N, 3) m, feats (B, N, C), allowed (B, K) bool: the parts of each cloud's category."""
        # the weights do not depend on the number of centres: a smaller cloud (a sparser scan) takes fewer
        ix = compute_indices(xyz, seg_net(self.config.in_channels, xyz.shape[1], self.config))
        xyz1, f1 = self.sa1(xyz, feats, ix["sa1_idx"], ix["sa1_group"])
        xyz2, f2 = self.sa2(xyz1, f1, ix["sa2_idx"], ix["sa2_group"])
        g = self.sa3(xyz2, f2)
        u2 = self.fp1(g.unsqueeze(1).expand(-1, xyz2.shape[1], -1), f2)
        u1 = self.fp2(three_interpolate(u2, ix["fp2_idx"], ix["fp2_w"]), f1)
        u0 = self.fp3(three_interpolate(u1, ix["fp3_idx"], ix["fp3_w"]), feats)
        return self.head(u0).masked_fill(~allowed.unsqueeze(1), float("-inf"))


def _gather(a: np.ndarray | None, idx: np.ndarray) -> np.ndarray | None:
    if a is None:
        return None
    return np.take_along_axis(a, idx.reshape(*idx.shape, *([1] * (a.ndim - 2))), axis=1)


def train_segmentation(
    clouds: ToolClouds,
    train: np.ndarray,
    allowed: np.ndarray,
    source: FeatureSource,
    cfg: SegConfig,
    aug: ScanAugment,
    rng: np.random.Generator,
    seed: int,
) -> tuple[PartSegNet, list[float]]:
    """A network trained on the clouds `train` (indices) for cfg.steps AdamW steps of cross-entropy (cosine lr
    decay); every step
    draws cfg.batch clouds with replacement and augments them afresh. allowed (n_categories, K) bool: the parts
    of each category. Returns the model (eval mode) and the loss of every step. Deterministic for a seed, a
    generator state and a torch thread count."""
    if clouds.part is None:
        raise ValueError("training needs part labels")
    torch.manual_seed(seed)
    model = PartSegNet(source.channels, allowed.shape[1])
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    # cosine decay to 0: the last steps refine at a small rate instead of jittering at the peak one
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.steps)
    mask = torch.as_tensor(allowed)
    losses: list[float] = []
    model.train()
    with deterministic_mode():
        for _ in range(cfg.steps):
            pick = train[rng.integers(len(train), size=cfg.batch)]
            pts, nrm, idx = augment_scan(clouds.points[pick], clouds.normals[pick], aug, rng)
            feats = source.features(pts, nrm, _gather(clouds.given[pick] if clouds.given is not None else None, idx))
            labels = torch.as_tensor(np.take_along_axis(clouds.part[pick], idx, axis=1).astype(np.int64))
            logits = model(torch.as_tensor(pts), torch.as_tensor(feats), mask[clouds.category[pick]])
            loss = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), labels.reshape(-1))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            losses.append(float(loss.detach()))
    return model.eval(), losses


def load_segmentation(path: str | Path, in_channels: int, n_parts: int) -> PartSegNet:
    """The network the semantic stage saved (artifacts/semantic/model.pt, a state_dict), in eval mode."""
    model = PartSegNet(in_channels, n_parts)
    load_checkpoint(path, model)
    return model.eval()


@torch.no_grad()
def predict_parts(model: PartSegNet, clouds: ToolClouds, allowed: np.ndarray, source: FeatureSource) -> np.ndarray:
    """Part probabilities (T, N, K) float32 of every cloud as given (no augmentation); exactly 0 on the parts
    a cloud's category lacks, each point's summing to 1."""
    model.eval()
    mask = torch.as_tensor(allowed)
    out = []
    with deterministic_mode():
        for lo in range(0, len(clouds.points), PREDICT_CHUNK):
            sl = slice(lo, lo + PREDICT_CHUNK)
            pts = clouds.points[sl].astype(np.float32)
            feats = source.features(pts, clouds.normals[sl], None if clouds.given is None else clouds.given[sl])
            logits = model(torch.as_tensor(pts), torch.as_tensor(feats), mask[clouds.category[sl]])
            out.append(torch.softmax(logits, dim=-1).numpy())
    k = allowed.shape[1]
    return np.concatenate(out) if out else np.zeros((0, clouds.points.shape[1], k), np.float32)


def part_iou(pred: np.ndarray, true: np.ndarray, category: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """IoU (n_categories, K) of every part of every category, pooled over all points of the clouds of that
    category: |pred = k and true = k| / |pred = k or true = k|. NaN where the part is not the category's or
    its union is empty (no cloud of the category has the part, nor is it predicted): an empty union has no
    IoU, and counting it as 1 (or 0) would score a part that was never there.
    pred, true (T, N) part indices; category (T,); allowed (n_categories, K) bool."""
    n_cat, k = allowed.shape
    cat = np.broadcast_to(np.asarray(category)[:, None], np.shape(true)).ravel()
    p, t = np.asarray(pred).ravel(), np.asarray(true).ravel()
    size = n_cat * k
    inter = np.bincount(cat * k + t, weights=(p == t), minlength=size)
    union = np.bincount(cat * k + t, minlength=size) + np.bincount(cat * k + p, minlength=size) - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = (inter / union).reshape(n_cat, k)
    iou[(union.reshape(n_cat, k) == 0) | ~allowed] = np.nan
    return iou


def iou_summary(
    iou: np.ndarray, category_names: list[str], part_names: list[str], allowed: np.ndarray
) -> dict[str, object]:
    """{category: {part: IoU, ..., "miou": mean of its parts' IoUs}, "miou": mean over the categories} with
    None for NaN (JSON null): a category's mIoU over its parts with an IoU, the mean over categories with one
    (the category-averaged mIoU of part segmentation benchmarks)."""
    out: dict[str, object] = {}
    means = []
    for c, name in enumerate(category_names):
        parts = {part_names[j]: _num(iou[c, j]) for j in np.flatnonzero(allowed[c])}
        row = iou[c][allowed[c]]
        m = float(np.nanmean(row)) if np.isfinite(row).any() else float("nan")
        out[name] = {**parts, "miou": _num(m)}
        if np.isfinite(m):
            means.append(m)
    out["miou"] = _num(float(np.mean(means))) if means else None
    return out


def _num(x: float) -> float | None:
    return None if not np.isfinite(x) else round(float(x), 6)
