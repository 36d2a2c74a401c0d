"""Turn one frame's arrays (sim or real, already read) into a network sample of a given variant."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from learning.clouds import (
    TYPE_TACTILE,
    Augment,
    GeometryAugment,
    Sample,
    augment,
    index_samples,
    make_sample,
    marker_history,
    perturb_geometry,
    sample_environment_points,
    with_indices,
)
from learning.pointnet2 import NetConfig
from learning.variants import Variant
from physics.pads import PadModel

FEATURE_SCALE = 1e3  # marker features in mm: metres would put the signal (~1e-4) under every noise floor
#: the episode's rest: the mean marker field of its first frames, before contact (replay.rest_frames' default)
REST_FRAMES = 5
#: how the model sees the marker history: as the sensor reports it, or relative to the episode's rest
#: (`train.tactile_reference`, recorded in the model's config.json `cloud`, learning/model_dir.py; docs/robustness.md)
TactileReference = Literal["absolute", "rest"]


@dataclass(frozen=True)
class FrameInputs:
    """A frame as the model sees it, whatever its source: all positions in the world frame."""

    tool_points: np.ndarray  # (P, 3)
    env_vertices: np.ndarray  # (V, 3) environment mesh the cloud samples
    env_faces: np.ndarray  # (F, 3)
    marker_positions: np.ndarray  # (2, 63, 3)
    history: np.ndarray  # (5, 2, 63, 3) marker field in metres, oldest first
    prob: np.ndarray | None = None  # (P,)
    force: np.ndarray | None = None  # (P, 3) world frame
    rest: np.ndarray | None = None  # (2, 63, 3) the episode's rest field (m): mean of its first REST_FRAMES
    tool_normals: np.ndarray | None = None  # (P, 3) outward normals, world frame (sim only: one-sided views)


def frame_inputs(
    points_world: np.ndarray,
    mesh: tuple[np.ndarray, np.ndarray],
    half_gap: float,
    hand_pose: np.ndarray,
    episode_markers: np.ndarray,
    index: int,
    prob: np.ndarray | None = None,
    force: np.ndarray | None = None,
    tool_normals: np.ndarray | None = None,
) -> FrameInputs:
    """Frame `index` of an episode as the model sees it: the pads' nominal marker positions at the hand pose,
    the marker history of the episode's markers (F_e, 2, 63, 3) up to it, and the episode's rest field: the
    mean of its first REST_FRAMES frames, of those up to `index` (causal: a stream has them by then). The one
    assembly of the pipeline's sources (stages/datasets.py) and of `scf predict` (learning/predict.py)."""
    markers_world = PadModel.nominal(1.0, 1.0, half_gap).marker_positions_world(hand_pose)
    rest = np.asarray(episode_markers[: min(REST_FRAMES, index + 1)], dtype=np.float64).mean(0)
    return FrameInputs(
        points_world,
        mesh[0],
        mesh[1],
        markers_world,
        marker_history(episode_markers, index),
        prob,
        force,
        rest,
        tool_normals,
    )


def tactile_features(frame: FrameInputs, reference: TactileReference = "absolute") -> np.ndarray:
    """The frame's marker history (5, 2, 63, 3) in the model's units (mm), absolute or minus the episode's rest:
    a constant offset of every frame (a preload, a depth baseline) cancels in the latter."""
    if reference == "absolute":
        return frame.history * FEATURE_SCALE
    if reference != "rest":
        raise ValueError(f"tactile reference must be 'absolute' or 'rest', not {reference!r}")
    if frame.rest is None:
        raise ValueError("tactile reference 'rest': the frame carries no rest field (built outside frame_inputs)")
    return (np.asarray(frame.history, dtype=np.float64) - frame.rest) * FEATURE_SCALE


def perturb_frames(frames: list[FrameInputs], geo: GeometryAugment, rng: np.random.Generator) -> list[FrameInputs]:
    """`perturb_geometry` of the frames (learning/clouds.py): tool points moved about the grasp centre (the pads'
    marker centroid), environment shifted by a table-height error, one-sided views where the frames carry
    normals; labels gathered with the kept points. Off (`geo` all 0): the frames themselves, no draws."""
    if not geo.active or not frames:
        return list(frames)
    points = np.stack([f.tool_points for f in frames])
    centres = np.stack([f.marker_positions.reshape(-1, 3).mean(0) for f in frames])
    normals = None if any(f.tool_normals is None for f in frames) else np.stack([f.tool_normals for f in frames])
    pert = perturb_geometry(points, centres, normals, geo, rng)
    out = []
    for k, f in enumerate(frames):
        rows = pert.rows[k]
        env = np.asarray(f.env_vertices, dtype=np.float64) + np.array([0.0, 0.0, pert.env_shift[k]])
        out.append(
            replace(
                f,
                tool_points=pert.points[k],
                env_vertices=env,
                prob=None if f.prob is None else f.prob[rows],
                force=None if f.force is None else f.force[rows],
                tool_normals=None if f.tool_normals is None else f.tool_normals[rows],
            )
        )
    return out


def compose_sample(
    frame: FrameInputs,
    variant: Variant,
    rng: np.random.Generator,
    aug: Augment,
    n_env: int = 512,
    env_radius: float = 0.1,
    reference: TactileReference = "absolute",
) -> Sample:
    """Compose and augment one sample, without indices (deterministic given rng)."""
    env = sample_environment_points(
        frame.env_vertices, frame.env_faces, frame.tool_points.mean(0), rng, n=n_env, radius=env_radius
    )
    sample = make_sample(
        frame.tool_points,
        env,
        frame.marker_positions.reshape(-1, 3),
        tactile_features(frame, reference),
        frame.prob,
        frame.force,
        tactile=variant.tactile,
    )
    if variant.drop_tactile_points:
        keep = sample.feats[:, 0] != TYPE_TACTILE
        sample = replace(sample, xyz=sample.xyz[keep], feats=sample.feats[keep])
    return augment(sample, aug, rng)


def build_sample(
    frame: FrameInputs,
    variant: Variant,
    rng: np.random.Generator,
    aug: Augment,
    net: NetConfig,
    n_env: int = 512,
    env_radius: float = 0.1,
    reference: TactileReference = "absolute",
) -> Sample:
    """Compose, augment and index one sample (deterministic given rng)."""
    return with_indices(compose_sample(frame, variant, rng, aug, n_env, env_radius, reference), net)


def build_samples(
    frames: list[FrameInputs],
    variant: Variant,
    rng: np.random.Generator,
    aug: Augment,
    net: NetConfig,
    n_env: int = 512,
    env_radius: float = 0.1,
    reference: TactileReference = "absolute",
) -> list[Sample]:
    """`build_sample` of every frame (the same rng stream, frame after frame), indexed in batches."""
    return index_samples([compose_sample(f, variant, rng, aug, n_env, env_radius, reference) for f in frames], net)
