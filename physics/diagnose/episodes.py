"""The evidence diagnose works on: measured episodes beside the model's sensor state, and the noise floor.

Each episode is compared relative to its own rest reference (the mean of its approach frames, before
contact): a rig zeroes its markers per trial, and the grip preload, which the model does not know
per trial, only shifts that rest. The comparison is like for like: the measured field gets the same
post-processing filters as the model's (none by default, docs/design.md 8 / docs/decisions.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from physics.pads import MARKERS, PADS
from physics.sensor import FilterConfig, apply_filters
from physics.sensor_state import PHASE_APPROACH, SensorState

#: 1 / Phi^-1(3/4): turns a median absolute deviation into a Gaussian standard deviation
MAD_TO_SIGMA = 1.482602218505602


@dataclass(frozen=True, eq=False)
class Episode:
    """One measured trial: the model's sensor state for it and the markers the rig reported (T, 2, 63, 3) m."""

    state: SensorState
    measured: np.ndarray
    category: str = ""
    name: str = ""

    def __post_init__(self) -> None:
        m = np.asarray(self.measured, dtype=np.float64)
        expected = (self.state.frames, PADS, MARKERS, 3)
        if m.shape != expected:
            raise ValueError(f"Episode {self.name!r}.measured: expected shape {expected}, found {m.shape}")
        if not np.all(np.isfinite(m)):
            raise ValueError(f"Episode {self.name!r}.measured: expected finite values, found NaN or inf")
        object.__setattr__(self, "measured", m)

    @cached_property
    def rest(self) -> slice:
        """The approach frames before the first contact frame (all of them: more frames, a quieter rest)."""
        phase = self.state.phase
        n = int(np.argmax(phase != PHASE_APPROACH)) if np.any(phase != PHASE_APPROACH) else len(phase)
        return slice(0, max(n, 1))


def relative(field: np.ndarray, rest: slice) -> np.ndarray:
    """field minus its rest reference (the mean over the rest frames)."""
    return field - field[rest].mean(axis=0)


def observed(episode: Episode, filters: FilterConfig) -> np.ndarray:
    """The measured field as diagnose compares it: through the model's filters, relative to its rest."""
    return relative(apply_filters(episode.measured, episode.state, filters), episode.rest)


def _mad_sigma(diffs: np.ndarray) -> float:
    """The Gaussian std of white noise from its frame-to-frame differences (robust: MAD; a difference of
    white noise has std sigma sqrt(2))."""
    return float(MAD_TO_SIGMA * np.median(np.abs(diffs - np.median(diffs))) / np.sqrt(2.0))


def _rest_diffs(episode: Episode) -> np.ndarray:
    return np.diff(episode.measured[episode.rest], axis=0).ravel()


def noise_sigma(episodes: list[Episode]) -> float:
    """Tracking noise std from frame-to-frame differences of the raw rest frames (robust: MAD).

    Differences cancel a constant rest and halve a slow trend; a difference of white noise has std
    sigma sqrt(2). Frames that are not at rest (contact) never enter: their change is signal.
    """
    diffs = [_rest_diffs(e) for e in episodes if e.rest.stop >= 3]
    if not diffs:
        raise ValueError("noise floor: no episode has 3 or more approach frames (phase 0) before contact")
    return _mad_sigma(np.concatenate(diffs))


def episode_sigmas(episodes: list[Episode], pooled: float) -> np.ndarray:
    """(E,) each episode's tracking std from its own rest frames (`noise_sigma` of it alone); the `pooled`
    one for an episode with fewer than 3 rest frames."""
    return np.array([_mad_sigma(_rest_diffs(e)) if e.rest.stop >= 3 else pooled for e in episodes])


def floor_mse(
    episodes: list[Episode], sigmas: np.ndarray, filters: FilterConfig, rng: np.random.Generator
) -> np.ndarray:
    """(E,) per episode, the MSE of white noise of std `sigmas[e]` drawn through the same filters and rest
    subtraction as the data: what a perfect model would leave in that episode."""
    return np.array(
        [
            float(
                np.mean(
                    relative(apply_filters(s * rng.standard_normal(e.measured.shape), e.state, filters), e.rest) ** 2
                )
            )
            for e, s in zip(episodes, sigmas, strict=True)
        ]
    )


def noise_floor(episodes: list[Episode], sigma: float, filters: FilterConfig, seed: int) -> float:
    """Held-out RMSE a perfect model would reach: white noise of std `sigma` through the comparison.

    Drawn once per episode through the same filters and rest subtraction as the data (so the rest
    reference's own noise and any smoothing are accounted for), averaged like the held-out RMSE.
    """
    mse = floor_mse(episodes, np.full(len(episodes), sigma), filters, np.random.default_rng(seed))
    return float(np.sqrt(np.mean(mse)))
