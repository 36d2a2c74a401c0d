"""Inputs of the part-segmentation network: scan-like augmentation and the pluggable per-point feature sources.

A feature source turns a batch of (augmented) clouds into the network's per-point input channels. The built-in
sources compute them from the geometry; `GivenFeatures` passes through per-point features the user computed
elsewhere (e.g. a vision model), gathered with the same point index as the augmented cloud, so a partial view
keeps each point's own feature. docs/semantic.md describes the interface with a runnable example.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from schemas.params.semantic import SemanticParams

_D = SemanticParams()
#: the tools' size (m): coordinates as features are divided by it, so every input channel is of order one
TOOL_SCALE = 0.1
#: a one-sided view keeping fewer than this fraction of the points is redrawn as the full cloud: a view along
#: a thin blade's edge sees almost nothing, and a cloud of a few duplicated points teaches nothing
MIN_VIEW_FRACTION = 0.125


class FeatureSource(Protocol):
    """Per-point input features: `features(points, normals, given)` -> (B, N, channels) float32.

    points, normals (B, N, 3) are the cloud as the network sees it (augmented while training); given (B, N, C)
    the user's per-point features of the same points (None unless the source needs them)."""

    name: str
    channels: int

    def features(self, points: np.ndarray, normals: np.ndarray, given: np.ndarray | None) -> np.ndarray: ...


@dataclass(frozen=True)
class XYZ:
    """Coordinates only (the default): the part of a point follows from where it lies on the tool."""

    name: str = "xyz"
    channels: int = 3

    def features(self, points: np.ndarray, normals: np.ndarray, given: np.ndarray | None) -> np.ndarray:
        return (points / TOOL_SCALE).astype(np.float32)


@dataclass(frozen=True)
class XYZNormals:
    """Coordinates and outward normals: an edge's normals turn where its coordinates barely move."""

    name: str = "xyz+normals"
    channels: int = 6

    def features(self, points: np.ndarray, normals: np.ndarray, given: np.ndarray | None) -> np.ndarray:
        return np.concatenate([points / TOOL_SCALE, normals], axis=-1).astype(np.float32)


@dataclass(frozen=True)
class GivenFeatures:
    """The user's own per-point features (`channels` of them), passed through unchanged."""

    channels: int
    name: str = "file"

    def features(self, points: np.ndarray, normals: np.ndarray, given: np.ndarray | None) -> np.ndarray:
        if given is None or given.shape != (*points.shape[:2], self.channels):
            found = None if given is None else given.shape
            raise ValueError(f"given features: expected shape {(*points.shape[:2], self.channels)}, found {found}")
        return given.astype(np.float32)


#: the sources a params name selects; `file` is GivenFeatures, built with the file's channel count
BUILT_IN: dict[str, FeatureSource] = {s.name: s for s in (XYZ(), XYZNormals())}


@dataclass(frozen=True)
class ScanAugment:
    """What a real scan does to a tool cloud; the defaults are params section `semantic`'s."""

    noise: float = _D.noise  # m, Gaussian on every coordinate
    scale: float = _D.scale  # isotropic scale in 1 ± scale
    rotation_deg: float = _D.rotation_deg  # about z, uniform in ± this
    partial: float = _D.partial  # fraction of clouds seen from one side
    flip: float = _D.flip  # fraction of clouds turned end over end (the working end up)

    @classmethod
    def none(cls) -> ScanAugment:
        return cls(0.0, 0.0, 0.0, 0.0, 0.0)


def flip_end_over_end(points: np.ndarray, normals: np.ndarray, which: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The clouds `which` (B,) bool of a batch (B, N, 3) turned half a turn about x, then shifted along z so
    they span the z range they spanned: the working end at the top, the handle at z = 0. A tool whose frame
    is not yet known (not yet picked up) is seen either way up."""
    turn = np.where(which, -1.0, 1.0)[:, None]
    p, nr = points.copy(), normals.copy()
    z = points[..., 2]
    p[..., 1] *= turn
    p[..., 2] = np.where(which[:, None], z.max(axis=1, keepdims=True) + z.min(axis=1, keepdims=True) - z, z)
    nr[..., 1] *= turn
    nr[..., 2] *= turn
    return p, nr


def one_sided_view(
    normals: np.ndarray, partial: float, rng: np.random.Generator, view: np.ndarray | None = None
) -> np.ndarray:
    """Point index (B, N) of a one-sided view of each cloud, resampled to N points.

    A `partial` fraction of the clouds keep only the points whose outward normal faces a view direction
    (n . v > 0; `view` (B, 3) unit, else drawn uniformly on the sphere): what one depth camera sees of a convex
    part, where a cut by a plane would keep back faces the camera cannot see. The kept points come first, in
    their order, and the rest of the N slots repeat kept points drawn uniformly, so shapes stay fixed and no
    point is invented. The other clouds keep every point (the identity index), as does a view keeping under
    MIN_VIEW_FRACTION of the points."""
    b, n = normals.shape[:2]
    if view is None:
        view = rng.normal(size=(b, 3))
        view /= np.linalg.norm(view, axis=1, keepdims=True)
    keep = np.einsum("bnk,bk->bn", normals, view) > 0.0
    one_sided = (rng.random(b) < partial) & (keep.sum(axis=1) >= MIN_VIEW_FRACTION * n)
    keep[~one_sided] = True
    order = np.argsort(~keep, axis=1, kind="stable")  # kept points first, in their order
    k = keep.sum(axis=1, keepdims=True)
    j = np.arange(n)[None, :]
    fill = np.floor(rng.random((b, n)) * k).astype(np.int64)  # a uniform kept slot for each empty one
    return np.take_along_axis(order, np.where(j < k, j, fill), axis=1)


def augment_scan(
    points: np.ndarray, normals: np.ndarray, aug: ScanAugment, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, normals, index) of a batch (B, N, 3) as a scan might see it: a one-sided view (index into the
    original points, to gather labels and given features with), a turn end over end for a `flip` fraction, a
    rotation about z, an isotropic scale, noise. flip 0 draws nothing for it (the draws of a config without it
    stay as they were)."""
    b = points.shape[0]
    idx = one_sided_view(normals, aug.partial, rng)
    p = np.take_along_axis(points, idx[..., None], axis=1)
    nr = np.take_along_axis(normals, idx[..., None], axis=1)
    if aug.flip > 0.0:
        p, nr = flip_end_over_end(p, nr, rng.random(b) < aug.flip)
    theta = np.deg2rad(aug.rotation_deg) * rng.uniform(-1.0, 1.0, b)
    c, s = np.cos(theta), np.sin(theta)
    rot = np.zeros((b, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    scale = 1.0 + aug.scale * rng.uniform(-1.0, 1.0, (b, 1, 1))
    p = np.einsum("bij,bnj->bni", rot, p) * scale + aug.noise * rng.normal(size=p.shape)
    nr = np.einsum("bij,bnj->bni", rot, nr)
    return p.astype(np.float32), nr.astype(np.float32), idx
