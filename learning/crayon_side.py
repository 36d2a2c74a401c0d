"""The crayon-side test: which end of a crayon lying on a holder to approach, from its scan (docs/crayon-side.md).

A crayon lies on a holder in a random pose: its long axis horizontal at a random yaw (so its tip points either
way), rolled at random about that axis. A camera above the holder scans it: the points facing the camera, with
noise. The scan is put in its principal frame: z along its long axis, from 0 at one end, the sign of that
axis fixed by a world rule that knows nothing of the tip. The decision is binary: approach the +z end or the
-z end; the right one is the handle's (the body's), never the tip's.

Two policies decide it, trained the same way on the same scans and differing in their inputs only:
`semantic` sees the points, the contact field and the semantic field's crayon part probabilities (body, tip)
from the semantic stage's network run on the scan; `baseline` the points and the contact field. The contact
field of a crayon on a holder, before any grasp, is zero at every point: the gripper's tactile sensors touch
nothing, and the contact-field model is a function of them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from learning.semantic_data import TOOL_SCALE, one_sided_view
from learning.train import deterministic_mode
from physics.tools import ToolGeometry, build_tool, draw_dims
from schemas.params.crayon_side import CrayonSideParams
from schemas.params.tools import ToolsParams

_D = CrayonSideParams()
TIP_DIMS = ("tip_length", "tip_radius_ratio", "tip_offset_ratio")
#: channels of the contact field the policies see (contact probability; zero before the grasp)
CONTACT_CHANNELS = 1


def crayons(
    ranges: Mapping[str, tuple[float, float]], count: int, tools: ToolsParams, rng: np.random.Generator
) -> list[ToolGeometry]:
    """`count` procedural crayons, their dimensions drawn uniformly from `ranges` (physics.tools' generator)."""
    return [
        build_tool(
            "crayon",
            draw_dims("crayon", ranges, rng),
            density=tools.density.crayon,
            grasp_fraction=tools.grasp_fraction,
            n_points=tools.points,
            n_dense=tools.dense_samples,
            rng=rng,
        )
        for _ in range(count)
    ]


def disjoint_tip_dims(unseen: Mapping[str, tuple[float, float]], seen: Mapping[str, tuple[float, float]]) -> list[str]:
    """The tip dimensions whose unseen range does not meet the seen one (closed intervals)."""
    return [d for d in TIP_DIMS if unseen[d][0] > seen[d][1] or unseen[d][1] < seen[d][0]]


@dataclass(frozen=True)
class ScanConfig:
    """How the holder's camera sees the crayon; the defaults are params section `crayon_side`'s."""

    noise: float = _D.noise  # m
    view_tilt_deg: float = _D.view_tilt_deg


@dataclass(frozen=True)
class Scans:
    """Scans in their principal frames: points, normals (B, N, 3); part (B, N) the points' true parts (for the
    semantic field's score only, never a policy input); handle_high (B,) the truth: the handle at the +z end."""

    points: np.ndarray
    normals: np.ndarray
    part: np.ndarray
    handle_high: np.ndarray


def _rot_z(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    r = np.zeros((len(a), 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
    return r


#: lays a tool down: its z (long axis) onto the world x, a quarter turn about y
_LAY = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def principal_frame(points: np.ndarray) -> np.ndarray:
    """(3, 3) rows e1, e2, axis of a cloud (N, 3): its principal axes, the long one last, the long axis's sign
    chosen by the world (positive x, else positive y), e1 = e2 x axis."""
    centred = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    axis, e2 = vt[0], vt[1]
    if axis[0] < 0 or (axis[0] == 0 and axis[1] < 0):
        axis = -axis
    return np.stack([np.cross(e2, axis), e2, axis])


def scan(tools: list[ToolGeometry], which: np.ndarray, cfg: ScanConfig, rng: np.random.Generator) -> Scans:
    """One scan of tools[which[i]] per entry of `which`, each in a pose of its own (roll, yaw, camera, noise)."""
    pts = np.stack([tools[i].points for i in which])
    nrm = np.stack([tools[i].normals for i in which])
    part = np.stack([tools[i].part for i in which])
    b = len(which)
    rot = _rot_z(rng.uniform(0.0, 2 * np.pi, b)) @ _LAY @ _rot_z(rng.uniform(0.0, 2 * np.pi, b))
    centre = pts.mean(axis=1, keepdims=True)
    world = np.einsum("bij,bnj->bni", rot, pts - centre)
    world_n = np.einsum("bij,bnj->bni", rot, nrm)
    handle = rot[:, :, 2]  # the tool's +z, from the tip towards the handle
    tilt = np.deg2rad(cfg.view_tilt_deg) * rng.random(b)
    azimuth = rng.uniform(0.0, 2 * np.pi, b)
    view = np.stack([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)], axis=1)
    idx = one_sided_view(world_n, 1.0, rng, view=view)
    world = np.take_along_axis(world, idx[..., None], axis=1) + cfg.noise * rng.normal(size=world.shape)
    world_n = np.take_along_axis(world_n, idx[..., None], axis=1)
    out_p, out_n, high = np.empty_like(world), np.empty_like(world_n), np.empty(b, bool)
    for k in range(b):
        frame = principal_frame(world[k])
        local = (world[k] - world[k].mean(axis=0)) @ frame.T
        local[:, 2] -= local[:, 2].min()
        out_p[k], out_n[k] = local, world_n[k] @ frame.T
        high[k] = handle[k] @ frame[2] > 0
    return Scans(out_p.astype(np.float32), out_n.astype(np.float32), np.take_along_axis(part, idx, axis=1), high)


def policy_inputs(s: Scans, semantic: np.ndarray | None) -> np.ndarray:
    """(B, N, C) float32 per-point inputs: the points about the middle of the scan's extent (/ TOOL_SCALE), the
    contact field (zero: no grasp yet), and the semantic field's crayon part probabilities where given."""
    p = s.points.astype(np.float64)
    mid = 0.5 * (p.max(axis=1, keepdims=True) + p.min(axis=1, keepdims=True))
    parts = [(p - mid) / TOOL_SCALE, np.zeros((*p.shape[:2], CONTACT_CHANNELS))]
    if semantic is not None:
        parts.append(semantic)
    return np.concatenate(parts, axis=-1).astype(np.float32)


@dataclass(frozen=True)
class PolicyConfig:
    """The policies' training; the defaults are params section `crayon_side`'s."""

    epochs: int = _D.epochs
    batch: int = _D.batch
    lr: float = _D.lr
    hidden: int = _D.hidden


class EndPolicy(nn.Module):
    """A PointNet-style classifier: a shared per-point MLP, max- and mean-pooled, then an MLP to one logit, the
    log-odds that the handle is the scan's +z end."""

    def __init__(self, in_channels: int, hidden: int) -> None:
        super().__init__()
        self.point = nn.Sequential(nn.Linear(in_channels, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.point(x)
        return self.head(torch.cat([f.amax(dim=1), f.mean(dim=1)], dim=-1)).squeeze(-1)


def train_policy(
    x: np.ndarray, handle_high: np.ndarray, cfg: PolicyConfig, rng: np.random.Generator, seed: int
) -> tuple[EndPolicy, list[float]]:
    """A policy fitted to the scans x (B, N, C) for cfg.epochs passes in shuffled batches (binary cross-entropy,
    Adam); the mean loss of every epoch. Deterministic for a seed, a generator state and a torch thread count."""
    torch.manual_seed(seed)
    model = EndPolicy(x.shape[-1], cfg.hidden)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    xt, yt = torch.as_tensor(x), torch.as_tensor(handle_high.astype(np.float32))
    losses = []
    model.train()
    with deterministic_mode():
        for _ in range(cfg.epochs):
            order = rng.permutation(len(x))
            total = 0.0
            for lo in range(0, len(x), cfg.batch):
                pick = torch.as_tensor(order[lo : lo + cfg.batch])
                loss = F.binary_cross_entropy_with_logits(model(xt[pick]), yt[pick])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(pick)
            losses.append(total / len(x))
    return model.eval(), losses


@torch.no_grad()
def decide(model: EndPolicy, x: np.ndarray) -> np.ndarray:
    """(B,) float logits: > 0 approaches the +z end."""
    with deterministic_mode():
        return model(torch.as_tensor(x)).numpy().astype(np.float64)


def oracle_side(points: np.ndarray, tip_prob: np.ndarray) -> np.ndarray:
    """(B,) bool, the rule a semantic field states outright: the handle is at +z when the tip's probability mass
    lies below the middle of the scan's extent. points (B, N, 3), tip_prob (B, N)."""
    z = points[..., 2]
    mid = 0.5 * (z.max(axis=1, keepdims=True) + z.min(axis=1, keepdims=True))
    return (tip_prob * (z - mid)).sum(axis=1) < 0
