"""The network's input clouds in pure arrays: their assembly, augmentations and batching (no zarr here).

Cloud layout (docs/design.md 7), N = 256 + 512 + 126 = 894 points, in this order:
    rows [0, 256)      tool points (world frame), the points labels and predictions live on
    rows [256, 768)    environment surface points around the tool
    rows [768, 894)    tactile markers in the world frame: pad 0 markers 0..62, then pad 1 markers 0..62
                       (marker index = row * 9 + col, physics/pads.py)

Feature layout, C_in = 16 channels per point:
    channel 0                 type: 0 tool, 1 environment, 2 tactile
    channel 1 + 3 s + c       marker history step s in 0..4 (0 oldest, 4 = the current frame),
                              component c in (u_x, u_y, e) (pad frame, as the sensor reports them);
                              tactile rows only, zeros elsewhere.
The `no-tactile` variant is the same cloud with the history zeroed (marker_history=None).
The `tactile-2d` variant keeps the marker positions in the cloud (type 2, zero history) and carries the
history as grids (2, 15, 7, 9) for the CNN, channel 3 s + c as above.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import torch

from learning.net_config import GRID_COLS, GRID_ROWS, PADS, NetConfig
from learning.ops import precompute_indices
from physics.rotations import rotvec_to_matrix
from schemas.base import any_positive
from schemas.params.train import StageSchedule, TrainParams

TYPE_TOOL, TYPE_ENV, TYPE_TACTILE = 0.0, 1.0, 2.0
HISTORY_STEPS = 5
MARKER_CHANNELS = 3  # u_x, u_y, e
MARKERS_PER_PAD = GRID_ROWS * GRID_COLS
IN_CHANNELS = 1 + HISTORY_STEPS * MARKER_CHANNELS


def compose_cloud(
    tool_points_world: np.ndarray,
    env_points: np.ndarray,
    marker_positions_world: np.ndarray,
    marker_history: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Stack tool, environment and tactile points -> xyz (N, 3), feats (N, 16), float32 (layout above).

    marker_history: (5, 2, 63, 3) from `marker_history`, or None for zero tactile features.
    """
    tool = np.asarray(tool_points_world, dtype=np.float32).reshape(-1, 3)
    env = np.asarray(env_points, dtype=np.float32).reshape(-1, 3)
    mk = np.asarray(marker_positions_world, dtype=np.float32).reshape(-1, 3)
    if mk.shape[0] != PADS * MARKERS_PER_PAD:
        raise ValueError(f"marker_positions_world: expected {PADS * MARKERS_PER_PAD} markers, got {mk.shape[0]}")
    xyz = np.concatenate([tool, env, mk])
    feats = np.zeros((xyz.shape[0], IN_CHANNELS), dtype=np.float32)
    feats[len(tool) : len(tool) + len(env), 0] = TYPE_ENV
    feats[len(tool) + len(env) :, 0] = TYPE_TACTILE
    if marker_history is not None:
        h = np.asarray(marker_history, dtype=np.float32)
        if h.shape != (HISTORY_STEPS, PADS, MARKERS_PER_PAD, MARKER_CHANNELS):
            raise ValueError(f"marker_history: expected {(HISTORY_STEPS, PADS, MARKERS_PER_PAD, 3)}, got {h.shape}")
        # (s, pad, m, c) -> (pad * 63 + m, 3 s + c)
        feats[len(tool) + len(env) :, 1:] = h.transpose(1, 2, 0, 3).reshape(PADS * MARKERS_PER_PAD, -1)
    return xyz, feats


def marker_history(markers: np.ndarray, t_index: int, steps: int = HISTORY_STEPS) -> np.ndarray:
    """The last `steps` frames up to t_index (oldest first) of one episode's markers (T, 2, 63, 3).

    Frames before the episode start repeat the first frame (clamped), so early frames still get a
    full-length history.
    """
    t = markers.shape[0]
    if not 0 <= t_index < t:
        raise IndexError(f"t_index {t_index} outside the episode's {t} frames")
    idx = np.clip(np.arange(t_index - steps + 1, t_index + 1), 0, t - 1)
    return np.asarray(markers[idx])


def tactile_grid(history: np.ndarray) -> np.ndarray:
    """History (5, 2, 63, 3) -> per-pad grids (2, 15, 7, 9) for the tactile-2d CNN (channel 3 s + c)."""
    h = np.asarray(history, dtype=np.float32)
    s, pads, m, c = h.shape
    return np.ascontiguousarray(h.transpose(1, 0, 3, 2).reshape(pads, s * c, GRID_ROWS, GRID_COLS))


def _sample_triangles(tri: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n area-weighted uniform points on the triangles (K, 3, 3)."""
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    k = rng.choice(len(tri), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1.0  # fold the unit square onto the triangle
    u, v = np.where(flip, 1.0 - u, u), np.where(flip, 1.0 - v, v)
    t = tri[k]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def _closest_distance(tri: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(closest point of each triangle (K, 3, 3) to c, its distance)."""
    import trimesh.triangles

    near = trimesh.triangles.closest_point(tri, np.broadcast_to(c, (len(tri), 3)))
    return near, np.linalg.norm(near - c, axis=1)


def _split4(tri: np.ndarray) -> np.ndarray:
    """Each triangle (K, 3, 3) as its four midpoint triangles of a quarter of its area, (4K, 3, 3)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, bc, ca = 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)
    return np.concatenate([np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])


def _triangles_reaching(tri: np.ndarray, c: np.ndarray, r: float, max_levels: int = 12) -> np.ndarray:
    """The parts of the triangles within r of c: triangles larger than the ball are split into quarters
    and the quarters out of reach dropped, so rejection sampling keeps most draws (a table top is
    a hundred times the ball's cross-section). The union of what is kept covers the ball's part of the
    surface exactly, so area-weighted draws on it stay uniform there. A quarter is dropped when its
    bounding box is out of reach (conservative: the box holds the triangle)."""
    for _ in range(max_levels):
        big = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(1) > r
        if not big.any():
            break
        tri = np.concatenate([tri[~big], _split4(tri[big])])
        box_gap = np.clip(c, tri.min(1), tri.max(1)) - c
        tri = tri[np.einsum("ij,ij->i", box_gap, box_gap) <= r * r]
    return tri


def sample_environment_points(
    env_mesh_vertices: np.ndarray,
    env_mesh_faces: np.ndarray,
    centre: np.ndarray,
    rng: np.random.Generator,
    n: int = 512,
    radius: float = 0.1,
    max_rounds: int = 64,
) -> np.ndarray:
    """n points uniform on the environment surface within `radius` of `centre` (the tool), (n, 3).

    Area-weighted sampling of the triangles that reach the ball (split down to the ball's size),
    keeping the draws inside it (rounds of rejection sampling, deterministic given rng). When no
    surface is within `radius`, the ball grows to d_min + radius / 2 (d_min: distance to the nearest
    surface), so the cloud always shows the nearest environment patch.
    """
    v = np.asarray(env_mesh_vertices, dtype=np.float64)
    tri = v[np.asarray(env_mesh_faces, dtype=np.int64)]
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    tri = tri[area > 0]
    near, d = _closest_distance(tri, c)
    r = max(radius, float(d.min()) + 0.5 * radius)
    cand = _triangles_reaching(tri[d <= r], c, r)
    kept: list[np.ndarray] = []
    count = 0
    for _ in range(max_rounds):
        p = _sample_triangles(cand, 2 * n, rng)
        p = p[np.linalg.norm(p - c, axis=1) <= r]
        kept.append(p)
        count += len(p)
        if count >= n:
            break
    pts = np.concatenate(kept)
    if len(pts) < n:  # sliver intersections: repeat what was found rather than fail
        pts = pts[np.arange(n) % max(len(pts), 1)] if len(pts) else np.broadcast_to(near[d.argmin()], (n, 3))
    return np.ascontiguousarray(pts[:n], dtype=np.float32)


@dataclass(frozen=True, eq=False)
class Sample:
    """One training/evaluation sample, numpy arrays (float32).

    xyz (N, 3), feats (N, 16); prob (T,) soft contact labels and force (T, 3) N on the T tool points
    (None at inference); grid (2, 15, 7, 9) for tactile-2d; indices from `with_indices`.
    """

    xyz: np.ndarray
    feats: np.ndarray
    prob: np.ndarray | None = None
    force: np.ndarray | None = None
    grid: np.ndarray | None = None
    indices: dict[str, torch.Tensor] | None = None


_TRAIN = TrainParams()  # the defaults of Augment


@dataclass(frozen=True)
class Augment:
    """Augmentation ranges (paper appendix): uniform translation per axis in +-translation (m), uniform
    rotation about z in +-rotation_deg, Gaussian jitter on coordinates (m), Gaussian tactile noise. The
    defaults are the train params' (its sim stage's ranges), so the two cannot disagree."""

    translation: float = _TRAIN.sim.translation
    rotation_deg: float = _TRAIN.sim.rotation_deg
    jitter: float = _TRAIN.jitter
    tactile_noise: float = _TRAIN.tactile_noise

    @classmethod
    def for_stage(cls, p: TrainParams, schedule: StageSchedule) -> Augment:
        """A training stage's augmentation: its schedule's ranges, the run's jitter and tactile noise."""
        return cls(schedule.translation, schedule.rotation_deg, p.jitter, p.tactile_noise)

    @classmethod
    def none(cls) -> Augment:
        return cls(0.0, 0.0, 0.0, 0.0)


def rotation_z(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def augment(sample: Sample, aug: Augment, rng: np.random.Generator) -> Sample:
    """Randomly move one sample as a rigid whole, then add noise; deterministic given rng.

    The rotation (about z through the cloud's centroid) and the translation act on every point alike,
    and the rotation turns the force targets too (world-frame vectors); marker features are pad-frame
    quantities and stay as they are. Jitter is per point and coordinate; tactile noise goes on the
    history channels of the tactile rows and on the grids, unless they are all zero (masked: the
    no-tactile and tactile-2d clouds stay masked).

    Precomputed indices are kept: farthest point sampling, ball groups and 3-NN depend only on
    distances, which a rigid motion preserves, so the indices of the un-augmented cloud are the ones
    of the moved cloud; the jitter (1 mm against 20-40 mm balls) is left out of the grouping, as
    if the sensor noise arrived after the neighbourhoods were formed. Computing them once per sample
    instead of once per epoch is most of the loader's cost (docs/decisions.md).
    """
    theta = math.radians(aug.rotation_deg) * rng.uniform(-1.0, 1.0)
    shift = aug.translation * rng.uniform(-1.0, 1.0, size=3)
    rot = rotation_z(theta)
    xyz = sample.xyz.astype(np.float64)
    centre = xyz.mean(0)
    xyz = (xyz - centre) @ rot.T + centre + shift
    if aug.jitter > 0:
        xyz = xyz + rng.normal(0.0, aug.jitter, size=xyz.shape)
    feats, grid = sample.feats, sample.grid
    if aug.tactile_noise > 0:
        feats = feats.copy()
        rows = feats[:, 0] == TYPE_TACTILE
        block = feats[rows, 1:]
        if np.any(block):
            feats[rows, 1:] = block + rng.normal(0.0, aug.tactile_noise, size=block.shape)
        if grid is not None and np.any(grid):
            grid = (grid + rng.normal(0.0, aug.tactile_noise, size=grid.shape)).astype(np.float32)
    force = None if sample.force is None else (sample.force.astype(np.float64) @ rot.T).astype(np.float32)
    return replace(sample, xyz=xyz.astype(np.float32), feats=feats, force=force, grid=grid)


@dataclass(frozen=True)
class GeometryAugment:
    """Geometric domain randomisation of the tool against its environment (0: off), drawn once per sample:
    the rig's errors the simulator's exact geometry lacks (docs/robustness.md). A rigid perturbation of the
    tool cloud about the grasp centre (Gaussian rotation vector, std `rotation_deg` per axis; Gaussian shift,
    std `translation` m per axis), the environment shifted in z by a Gaussian table-height error (std `table`
    m), and with probability `one_sided` a one-camera view: the tool points whose normals face away from a
    random camera are dropped and the visible ones redrawn (with replacement) back to the point count. The
    labels stay those of the true geometry: every kept point keeps its own prob and force."""

    rotation_deg: float = 0.0
    translation: float = 0.0
    table: float = 0.0
    one_sided: float = 0.0

    @property
    def active(self) -> bool:
        return any_positive(self)


#: the camera of a one-sided view: uniform azimuth, elevation uniform in this range (rad) above the horizon
CAMERA_ELEVATION = (0.2, 1.0)
#: a one-sided view keeps at least this fraction of the tool's points, else the frame keeps its full cloud
MIN_VISIBLE = 0.25


@dataclass(frozen=True)
class Perturbation:
    """What `perturb_geometry` did to F frames: the moved tool points (F, P, 3), the source row of every
    point (F, P) (the labels' and normals' gather index), and each frame's environment z shift (F,)."""

    points: np.ndarray
    rows: np.ndarray
    env_shift: np.ndarray


def perturb_geometry(
    points: np.ndarray, centres: np.ndarray, normals: np.ndarray | None, geo: GeometryAugment, rng: np.random.Generator
) -> Perturbation:
    """The `GeometryAugment` of F frames at once: tool points (F, P, 3) world frame, grasp centres (F, 3),
    outward normals (F, P, 3) world frame (None: no one-sided views). Deterministic given rng; every draw
    has a fixed shape, so a frame's perturbation depends only on the generator and F."""
    pts = np.asarray(points, dtype=np.float64)
    f, p = pts.shape[:2]
    c = np.asarray(centres, dtype=np.float64).reshape(f, 1, 3)
    rot = rotvec_to_matrix(np.radians(geo.rotation_deg) * rng.standard_normal((f, 3)))
    shift = geo.translation * rng.standard_normal((f, 1, 3))
    dz = geo.table * rng.standard_normal(f)
    moved = np.matmul(pts - c, rot.transpose(0, 2, 1)) + c + shift
    rows = np.broadcast_to(np.arange(p), (f, p))
    if geo.one_sided > 0 and normals is not None:
        az = rng.uniform(0.0, 2 * np.pi, f)
        el = rng.uniform(*CAMERA_ELEVATION, f)
        cam = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
        pick = rng.random(f) < geo.one_sided
        fill = rng.random((f, p))
        n = np.matmul(np.asarray(normals, dtype=np.float64), rot.transpose(0, 2, 1))  # the normals turn with the tool
        visible = np.einsum("fpk,fk->fp", n, cam) > 0.0
        count = visible.sum(1)
        use = pick & (count >= MIN_VISIBLE * p)
        visible[~use] = True
        count = visible.sum(1)
        order = np.argsort(~visible, axis=1, kind="stable")  # the visible rows first, in their order
        j = np.arange(p)
        redraw = np.take_along_axis(order, np.minimum((fill * count[:, None]).astype(np.int64), count[:, None] - 1), 1)
        rows = np.where(j < count[:, None], order, redraw)
        moved = np.take_along_axis(moved, rows[..., None], 1)
    return Perturbation(moved, np.ascontiguousarray(rows), dz)


def _f32(a: np.ndarray | None) -> np.ndarray | None:
    return None if a is None else np.asarray(a, dtype=np.float32)


#: how a sample carries the marker history: in the cloud (the paper's model and most variants),
#: nowhere (`no-tactile`), or as grids for the CNN (`tactile-2d`)
TactileMode = Literal["cloud", "none", "grid"]


def make_sample(
    tool_points_world: np.ndarray,
    env_points: np.ndarray,
    marker_positions_world: np.ndarray,
    history: np.ndarray,
    prob: np.ndarray | None = None,
    force: np.ndarray | None = None,
    tactile: TactileMode = "cloud",
) -> Sample:
    """One sample in the layout of the chosen tactile mode (history (5, 2, 63, 3) from `marker_history`)."""
    if tactile not in ("cloud", "none", "grid"):
        raise ValueError(f"tactile must be 'cloud', 'none' or 'grid', not {tactile!r}")
    xyz, feats = compose_cloud(
        tool_points_world, env_points, marker_positions_world, history if tactile == "cloud" else None
    )
    return Sample(xyz, feats, _f32(prob), _f32(force), tactile_grid(history) if tactile == "grid" else None)


def with_indices(sample: Sample, config: NetConfig) -> Sample:
    """The sample with its network indices precomputed (meant for the data loader's workers)."""
    return replace(sample, indices=precompute_indices(sample.xyz, config))


#: clouds indexed per call of `index_samples`: the FPS loop runs once for all of them
INDEX_CHUNK = 64


def index_samples(samples: Sequence[Sample], config: NetConfig, chunk: int = INDEX_CHUNK) -> list[Sample]:
    """Every sample with its indices, computed `chunk` clouds at a time (same-sized clouds batch together).

    Batching vectorises farthest point sampling over clouds: ~10x fewer Python iterations per sample
    than `with_indices` one by one. Each cloud's indices depend only on its own coordinates.
    """
    out: list[Sample | None] = [None] * len(samples)
    by_size: dict[int, list[int]] = {}
    for i, s in enumerate(samples):
        by_size.setdefault(s.xyz.shape[0], []).append(i)
    for members in by_size.values():
        for c in range(0, len(members), chunk):
            part = members[c : c + chunk]
            ix = precompute_indices(np.stack([samples[i].xyz for i in part]), config)
            for j, i in enumerate(part):
                out[i] = replace(samples[i], indices={k: v[j] for k, v in ix.items()})
    return out


@dataclass(eq=False)
class Batch:
    """A collated batch: xyz (B, N, 3), feats (B, N, C), prob (B, T), force (B, T, 3), tactile grids
    (B, 2, 15, 7, 9) and precomputed indices (batched) where the samples had them."""

    xyz: torch.Tensor
    feats: torch.Tensor
    prob: torch.Tensor | None = None
    force: torch.Tensor | None = None
    tactile: torch.Tensor | None = None
    indices: dict[str, torch.Tensor] | None = None

    @property
    def size(self) -> int:
        return self.xyz.shape[0]

    def to(self, device: torch.device | str) -> Batch:
        def mv(t: torch.Tensor | None) -> torch.Tensor | None:
            return None if t is None else t.to(device)

        ix = None if self.indices is None else {k: v.to(device) for k, v in self.indices.items()}
        return Batch(mv(self.xyz), mv(self.feats), mv(self.prob), mv(self.force), mv(self.tactile), ix)


def _stack(arrays: list[np.ndarray | None], name: str) -> torch.Tensor | None:
    if all(a is None for a in arrays):
        return None
    if any(a is None for a in arrays):
        raise ValueError(f"collate: '{name}' is missing on some samples only")
    return torch.from_numpy(np.stack([np.asarray(a, dtype=np.float32) for a in arrays]))


def collate(samples: Sequence[Sample]) -> Batch:
    """Stack samples into a Batch; indices are kept only if every sample has them."""
    ix = None
    if all(s.indices is not None for s in samples):
        ix = {k: torch.stack([s.indices[k] for s in samples]) for k in samples[0].indices}
    return Batch(
        xyz=_stack([s.xyz for s in samples], "xyz"),
        feats=_stack([s.feats for s in samples], "feats"),
        prob=_stack([s.prob for s in samples], "prob"),
        force=_stack([s.force for s in samples], "force"),
        tactile=_stack([s.grid for s in samples], "grid"),
        indices=ix,
    )


def iterate_batches(
    samples: Sequence[Sample], batch_size: int, rng: np.random.Generator | None = None
) -> Iterator[Batch]:
    """Batches in order, or shuffled by rng (deterministic given it); the last batch may be short."""
    order = np.arange(len(samples)) if rng is None else rng.permutation(len(samples))
    for i in range(0, len(order), batch_size):
        yield collate([samples[j] for j in order[i : i + batch_size]])
