"""Helpers shared by stages that map over the episodes of dynamics.zarr."""

from __future__ import annotations

from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from physics.scene import EpisodeRanges, EpisodeRecord, EpisodeSpec, SceneConfig, SimulationUnstable
from physics.simulation import simulate_episode
from physics.tools import ToolGeometry
from pipeline.errors import UserError
from pipeline.store import Artifact, RowReader
from schemas.base import config_from
from schemas.params.scene import SceneParams


def episode_slices(dyn: Artifact) -> Iterator[tuple[int, slice]]:
    """(episode index, frame slice) for every episode, in order."""
    off = dyn.numpy("frame_offsets")
    for e in range(len(off) - 1):
        yield e, slice(int(off[e]), int(off[e + 1]))


def episode_contacts(dyn: Artifact, frames: slice) -> dict[str, np.ndarray]:
    """The contact manifold arrays of a frame range, offsets rebased to start at 0."""
    off = dyn.numpy("contact_offsets")[frames.start : frames.stop + 1]
    lo, hi = int(off[0]), int(off[-1])
    return {
        "offsets": off - lo,
        "pos_world": dyn.numpy("contact_pos_world")[lo:hi],
        "normal": dyn.numpy("contact_normal")[lo:hi],
        "normal_force": dyn.numpy("contact_normal_force")[lo:hi],
    }


class ContactReader:
    """episode_contacts for episodes read in order, streaming: only the chunks around the episode are decoded."""

    NAMES: ClassVar[dict[str, str]] = {
        "pos_world": "contact_pos_world",
        "normal": "contact_normal",
        "normal_force": "contact_normal_force",
    }

    def __init__(self, dyn: Artifact) -> None:
        self.offsets = dyn.reader("contact_offsets")
        self.rows: dict[str, RowReader] = {k: dyn.reader(v) for k, v in self.NAMES.items()}

    def read(self, frames: slice) -> dict[str, np.ndarray]:
        off = self.offsets.read(frames.start, frames.stop + 1)
        lo, hi = int(off[0]), int(off[-1])
        return {"offsets": off - lo, **{k: r.read(lo, hi) for k, r in self.rows.items()}}


def simulate_item(item: tuple[ToolGeometry, EpisodeSpec], cfg: SceneConfig) -> EpisodeRecord:
    """One (tool, spec) item simulated on a worker; an unstable episode is a clear error naming it, not a traceback."""
    tool, spec = item
    try:
        return simulate_episode(tool, spec, cfg)
    except SimulationUnstable as exc:
        raise UserError(
            f"simulate: a {spec.category} episode ({spec.task}, table at {spec.environment.table_z} m) left the "
            f"pad model's range: {exc}. Lower scene.ranges.press_depth or check the scene params."
        ) from None


def scene_config(p: SceneParams) -> SceneConfig:
    """The physics scene config of a params section (the stage's params, or a world's own)."""
    return config_from(SceneConfig, p, ranges=config_from(EpisodeRanges, p.ranges))
