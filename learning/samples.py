"""Turn one frame's arrays (sim or real, already read) into a network sample of a given variant."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from learning.data import (
    TYPE_TACTILE,
    Augment,
    Sample,
    augment,
    index_samples,
    make_sample,
    marker_history,
    sample_environment_points,
    with_indices,
)
from learning.pointnet2 import NetConfig
from learning.variants import Variant
from physics.pads import PadModel

FEATURE_SCALE = 1e3  # marker features in mm: metres would put the signal (~1e-4) under every noise floor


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


def frame_inputs(points_world: np.ndarray, mesh: tuple[np.ndarray, np.ndarray], half_gap: float, hand_pose: np.ndarray,
                 episode_markers: np.ndarray, index: int, prob: np.ndarray | None = None,
                 force: np.ndarray | None = None) -> FrameInputs:
    """Frame `index` of an episode as the model sees it: the pads' nominal marker positions at the hand pose
    and the marker history of the episode's markers (F_e, 2, 63, 3) up to it. The one assembly of the
    pipeline's sources (stages/datasets.py) and of `scf predict` (learning/predict.py)."""
    markers_world = PadModel.nominal(1.0, 1.0, half_gap).marker_positions_world(hand_pose)
    return FrameInputs(points_world, mesh[0], mesh[1], markers_world, marker_history(episode_markers, index), prob, force)


def compose_sample(
    frame: FrameInputs, variant: Variant, rng: np.random.Generator, aug: Augment, n_env: int = 512,
    env_radius: float = 0.1,
) -> Sample:
    """Compose and augment one sample, without indices (deterministic given rng)."""
    env = sample_environment_points(frame.env_vertices, frame.env_faces, frame.tool_points.mean(0), rng, n=n_env,
                                    radius=env_radius)
    sample = make_sample(frame.tool_points, env, frame.marker_positions.reshape(-1, 3),
                         frame.history * FEATURE_SCALE, frame.prob, frame.force, tactile=variant.tactile)
    if variant.drop_tactile_points:
        keep = sample.feats[:, 0] != TYPE_TACTILE
        sample = replace(sample, xyz=sample.xyz[keep], feats=sample.feats[keep])
    return augment(sample, aug, rng)


def build_sample(
    frame: FrameInputs, variant: Variant, rng: np.random.Generator, aug: Augment, net: NetConfig, n_env: int = 512,
    env_radius: float = 0.1,
) -> Sample:
    """Compose, augment and index one sample (deterministic given rng)."""
    return with_indices(compose_sample(frame, variant, rng, aug, n_env, env_radius), net)


def build_samples(
    frames: list[FrameInputs], variant: Variant, rng: np.random.Generator, aug: Augment, net: NetConfig,
    n_env: int = 512, env_radius: float = 0.1,
) -> list[Sample]:
    """`build_sample` of every frame (the same rng stream, frame after frame), indexed in batches."""
    return index_samples([compose_sample(f, variant, rng, aug, n_env, env_radius) for f in frames], net)
