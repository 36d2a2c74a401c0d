"""The rig's pads as a nuisance per episode: the replay drives the model's pads, the rig's differ by episode.

The replay turns each episode's measured motion into loads through the model's own pads (the middle of the
simulator's ranges), while a rig's pads differ from pad to pad and from grasp to grasp within such ranges
(the simulator draws them per episode for that reason). The markers do not show it — the shear is k_t times
the same motion and the depth's preload offset leaves with the rest — but every effect that reads forces
does: partial slip's ratio F_t / (mu F_n) and friction limit mu p / k_t move with the normal ratio and the
preload, per episode (0.75-1.25 mu and more at the default ranges). One global mu then cannot fit every
episode, and partial slip fails its own per-episode test while a look-alike passes (docs/diagnose.md).

`PadSpread` says the episodes' pads are the replay's nominal ones and the rig's lie within ranges; a
candidate whose response depends on the pads (`pad_dependent`) is then fitted with each episode's
(normal ratio, preload) profiled on a grid within them (`PadProfile`). Nothing about one episode's pads
predicts another's, so they are profiled on every episode, the held-out ones too; the candidate's own
params stay held out. The model's own response does not depend on them (the rest removes the preload's
depth), so the baseline has nothing to profile. Without a spread (episodes whose pads are the sensor's own,
as in a simulation) nothing here runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from physics.diagnose.episodes import Episode
from physics.effects.base import Applied, Effect
from physics.pads import MARKERS
from physics.sensor import apply_level, gel_response


@dataclass(frozen=True)
class PadSpread:
    """Where the rig's pads may lie per episode: normal ratio k_n / k_t and preload (N) ranges; `levels`
    points per axis of the profile's coarse grid, then `refine` halvings of a pattern search around each
    episode's best (partial slip's stick radius and friction limit move with mu p: a few per cent off the
    rig's pads leaves twice the floor, so the coarse grid alone is not enough)."""

    normal_ratio: tuple[float, float]
    preload: tuple[float, float]
    levels: int = 5
    refine: int = 4

    @property
    def lower(self) -> np.ndarray:
        return np.array([self.normal_ratio[0], self.preload[0]], dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.array([self.normal_ratio[1], self.preload[1]], dtype=float)

    def grid(self) -> np.ndarray:
        """(V, 2) coarse grid of (normal ratio, preload)."""
        axes = [np.linspace(lo, hi, self.levels) for lo, hi in zip(self.lower, self.upper, strict=True)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)

    def offsets(self, level: int) -> np.ndarray:
        """(8, 2) the pattern search's steps around a point at `level` (0, 1, ...): the coarse spacing halved
        level + 1 times, along and across both axes."""
        step = (self.upper - self.lower) / max(self.levels - 1, 1) / 2.0 ** (level + 1)
        d = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1) if (i, j) != (0, 0)], dtype=float)
        return d * step


def pads_of(ep: Episode) -> np.ndarray:
    """(normal ratio, preload) of an episode's pads."""
    pad = ep.state.pad
    return np.array([pad.k_n / pad.k_t, pad.preload])


def at_pads(ep: Episode, normal_ratio: float, preload: float) -> Episode:
    """The episode with the rig's pads at (normal_ratio, preload): the same motion, so the same traction (k_t
    kept) and compression; the pressure is the preload's share plus k_n times the compression, as the replay
    computes it (physics.pads.PadModel.marker_loads)."""
    s, pad = ep.state, ep.state.pad
    n0 = pad.k_n / pad.k_t
    pressure = preload / MARKERS + (normal_ratio / n0) * (s.pressure - pad.preload / MARKERS)
    state = replace(s, pressure=pressure, pad=replace(pad, k_n=normal_ratio * pad.k_t, preload=preload))
    return Episode(state, ep.measured, category=ep.category, name=ep.name)


def pad_dependent(effect: type[Effect], episodes: Sequence[Episode], spread: PadSpread) -> bool:
    """Whether the effect reads the forces: its response (default params) to one field changes with the pads
    within `spread`, on the most loaded episode (the one whose pressure varies most). (The absolute depth's
    preload offset moves with the pads too, which only a time-varying gain sees: drift, < 1 um over an episode
    at its bound. That is the model's field, not the effect's reading, and is left alone.)"""
    ep = max(episodes, key=lambda e: float(np.ptp(e.state.pressure)))
    link = [Applied(effect(), effect.Params())]
    field = gel_response(ep.state)
    out = [
        apply_level(field, e.state, link, effect.level)
        for e in (at_pads(ep, *spread.lower), at_pads(ep, *spread.upper))
    ]
    return not np.allclose(out[0], out[1], rtol=0.0, atol=1e-12)
