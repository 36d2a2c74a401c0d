"""Whether a simulated episode's grasp is one the pads could have held (docs/decisions.md #50).

The pads are a linear stick model (physics.pads): they never slip and never let go, so an episode in which
pybullet jams the tool (knocked to ~1 rad in the pads, it is reported spinning while its pose stays put) is
still recorded, with a grasp wrench no grip carries and labels that teach nonsense. Two checks,
each on the grasp wrench the episode recorded, in G:

- grip limit: the pads hold the tool by friction. With preload P per pad, a load F_n along the pads' normal
  shifts it between the pads (P + F_n / 2 and P - F_n / 2: the sum is 2 P whatever delta, by the pads'
  symmetry) and the stick model splits the in-plane load F_t evenly, so the unloaded pad slips once
  F_t / 2 > mu (P - |F_n| / 2): the grip holds at most F_t = mu (2 P - |F_n|), nothing once |F_n| >= 2 P
  (that pad would have to pull). `grip_utilization` is F_t over that capacity (inf past 2 P).
- pad disagreement: the pads' load is what their spring model implies, K delta (= pads.wrench_from_loads of the
  markers' elastic loads), and the grasp wrench is K delta + D delta_dot. The two differ by the viscous force
  only, which a grip that sticks keeps small: `disagreement_tolerance` of the grip load 2 P is the tool moving
  8-33 cm/s along the pads or 2-11 cm/s across them (the scene's pad ranges), millimetres to centimetres in
  `min_frames`, where a held tool's delta stays within a few millimetres.

A frame beyond a limit for fewer than `min_frames` in a row is a transient the episode's labels absorb (a
crayon lifted off the table snaps back in the pads and settles); a sustained run is a jam. Moments are not
checked: each pad's load is summarised by its force.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics.pads import PAD_AXES, PadModel
from schemas.dynamics import IMPLAUSIBLE_REASONS

#: reason names, in the order of their bits in `Verdict.code` (bit i set: REASONS[i] holds); the artifact's too
REASONS = IMPLAUSIBLE_REASONS


@dataclass(frozen=True)
class Limits:
    """grip_friction: gel-on-handle Coulomb coefficient (physics.policy_env's grip slips past 2 mu P with the same
    mu = 1); disagreement_tolerance: share of the grip load 2 P the grasp wrench may differ from the pads' load by;
    min_frames: consecutive frames beyond a limit that make it sustained (3 frames, 0.1 s at 30 Hz)."""

    grip_friction: float = 1.0
    disagreement_tolerance: float = 0.05
    min_frames: int = 3

    def __post_init__(self) -> None:
        for name, value in (
            ("grip_friction", self.grip_friction),
            ("disagreement_tolerance", self.disagreement_tolerance),
        ):
            if not value > 0.0:
                raise ValueError(f"Limits.{name}: expected > 0, found {value}")
        if self.min_frames < 1:
            raise ValueError(f"Limits.min_frames: expected >= 1, found {self.min_frames}")


LIMITS = Limits()


@dataclass(frozen=True)
class Verdict:
    """One episode's checks: the reasons that hold, the peak grip utilization (1 = the most the grip holds), the
    peak force disagreement (N), and the longest run of frames (consecutive) beyond each limit."""

    reasons: tuple[str, ...]
    grip_utilization: float
    grip_frames: int
    disagreement: float
    disagreement_frames: int

    @property
    def implausible(self) -> bool:
        return bool(self.reasons)

    @property
    def code(self) -> int:
        """The reasons as bits (REASONS' order); 0 for a plausible episode."""
        return sum(1 << REASONS.index(r) for r in self.reasons)


def grip_utilization(wrench: np.ndarray, preload: float, friction: float) -> np.ndarray:
    """(T,) in-plane grasp force over what the grip holds at its normal load, mu (2 P - |F_n|); inf where
    |F_n| >= 2 P (a pad would pull)."""
    force = np.asarray(wrench, dtype=np.float64)[:, :3]
    normal = PAD_AXES[0, 2]  # both pads' normals lie along G's y
    f_n = force @ normal
    f_t = np.linalg.norm(force - f_n[:, None] * normal, axis=1)
    capacity = friction * (2.0 * preload - np.abs(f_n))
    held = capacity > 0.0
    return np.where(held, f_t / np.where(held, capacity, 1.0), np.inf)


def pad_disagreement(wrench: np.ndarray, delta: np.ndarray, pad: PadModel) -> np.ndarray:
    """(T,) |grasp force - the force of the pads' spring model at delta| (N)."""
    elastic = np.asarray(delta, dtype=np.float64) @ pad.stiffness().T
    return np.linalg.norm(np.asarray(wrench, dtype=np.float64)[:, :3] - elastic[:, :3], axis=1)


def longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of consecutive True in a 1-D mask."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return int((ends - starts).max()) if len(starts) else 0


def assess(wrench: np.ndarray, delta: np.ndarray, pad: PadModel, limits: Limits = LIMITS) -> Verdict:
    """The checks of one episode from its grasp wrench (T, 6), in-hand displacement (T, 6) and pads."""
    wrench, delta = np.asarray(wrench, dtype=np.float64), np.asarray(delta, dtype=np.float64)
    if wrench.ndim != 2 or wrench.shape[1] != 6 or delta.shape != wrench.shape:
        raise ValueError(f"assess: expected wrench and delta of shape (T, 6), found {wrench.shape} and {delta.shape}")
    if not pad.preload > 0.0:
        raise ValueError(f"assess: expected a pad preload > 0 N (the grip's normal load), found {pad.preload}")
    if len(wrench) == 0:
        return Verdict((), 0.0, 0, 0.0, 0)
    util = grip_utilization(wrench, pad.preload, limits.grip_friction)
    diff = pad_disagreement(wrench, delta, pad)
    grip_frames = longest_run(util > 1.0)
    diff_frames = longest_run(diff > limits.disagreement_tolerance * 2.0 * pad.preload)
    held = (grip_frames >= limits.min_frames, diff_frames >= limits.min_frames)
    return Verdict(
        reasons=tuple(r for r, h in zip(REASONS, held, strict=True) if h),
        grip_utilization=float(util.max()),
        grip_frames=grip_frames,
        disagreement=float(diff.max()),
        disagreement_frames=diff_frames,
    )
