"""What the sensor model reads of one episode: its loads and clocks (`SensorState`) and the covariates the
diagnose stage bins residuals by (docs/design.md 8), computed once, cached and read-only.

It sits below physics/sensor.py (the response) and physics/effects/ (which read a state), so both import it
and neither imports the other for its type. No I/O here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from physics.pads import MARKERS, PADS, PITCH, PadModel, marker_grid, marker_row_col

PHASE_APPROACH, PHASE_CONTACT, PHASE_LIFT = 0, 1, 2

#: names of the covariates, in the order `covariates()` returns them
COVARIATE_NAMES: tuple[str, ...] = (
    "load",
    "shear_ratio",
    "load_rate",
    "time_since_change",
    "session_time",
    "marker_row",
    "marker_col",
    "contact_distance",
)

#: |d(total pad load)/dt| below this fraction of the episode's peak rate counts as "not changing", so
#: round-off around a constant load does not reset `time_since_change` every frame
RATE_DEADBAND = 1e-3


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


#: what a state reads of an episode besides its clocks, pad and generator
LOAD_FIELDS = ("pressure", "traction", "slip_velocity", "phase")


def deformation_loads(
    pad: PadModel, delta: np.ndarray, delta_dot: np.ndarray, phase: np.ndarray
) -> dict[str, np.ndarray]:
    """The loads of pads deformed by delta (T, 6) at the rate delta_dot: elastic pressure and traction, slip."""
    pressure, traction = pad.marker_loads(delta)
    return {"pressure": pressure, "traction": traction, "slip_velocity": pad.slip_velocity(delta_dot), "phase": phase}


@dataclass(frozen=True, eq=False)
class SensorState:
    """Inputs of one episode and its derived covariates.

    t, session_time: (T,) s (episode time and time since the start of the recording session);
    pressure: (T, 2, 63) N; traction: (T, 2, 63, 2) N; slip_velocity: (T, 2, 63, 2) m/s;
    phase: (T,) int8, 0 approach, 1 contact, 2 lift; pad: the pad model; rng: the generator stochastic
    effects draw from (drawing advances it: build a fresh state, or generator, per reproducible run).
    """

    t: np.ndarray
    session_time: np.ndarray
    pressure: np.ndarray
    traction: np.ndarray
    slip_velocity: np.ndarray
    phase: np.ndarray
    pad: PadModel
    rng: np.random.Generator

    def __post_init__(self) -> None:
        conv = {
            "t": (np.float64, ()),
            "session_time": (np.float64, ()),
            "pressure": (np.float64, (PADS, MARKERS)),
            "traction": (np.float64, (PADS, MARKERS, 2)),
            "slip_velocity": (np.float64, (PADS, MARKERS, 2)),
            "phase": (np.int8, ()),
        }
        n = np.asarray(self.t).shape[0] if np.ndim(self.t) == 1 else -1
        if n < 1:
            raise ValueError(f"SensorState.t: expected shape (T,) with T >= 1, found {np.shape(self.t)}")
        for name, (dtype, tail) in conv.items():
            a = np.asarray(getattr(self, name), dtype=dtype)
            if a.shape != (n, *tail):
                raise ValueError(f"SensorState.{name}: expected shape {(n, *tail)}, found {a.shape}")
            object.__setattr__(self, name, a)
        if n > 1 and not np.all(np.diff(self.t) > 0):
            raise ValueError("SensorState.t: expected strictly increasing times")

    @classmethod
    def of_episode(
        cls,
        t: np.ndarray,
        session_time: np.ndarray,
        loads: Mapping[str, np.ndarray],
        pad: PadModel,
        rng: np.random.Generator,
    ) -> SensorState:
        """The one way to build a state: an episode's two clocks, its loads (any mapping holding LOAD_FIELDS:
        an artifact's rows, `EpisodeRecord.frame_arrays()`, `deformation_loads`), its pad and generator."""
        return cls(t=t, session_time=session_time, **{k: loads[k] for k in LOAD_FIELDS}, pad=pad, rng=rng)

    @property
    def frames(self) -> int:
        return int(self.t.shape[0])

    # --- loads ---------------------------------------------------------------------------------
    @cached_property
    def rest_pressure(self) -> np.ndarray:
        """First frame's pressure (2, 63): the grip preload, which is not "load"."""
        return _readonly(self.pressure[0].copy())

    @cached_property
    def load(self) -> np.ndarray:
        """Per-marker load magnitude |(tau, p - p_rest)| (T, 2, 63), N."""
        dp = self.pressure - self.rest_pressure
        return _readonly(np.sqrt(np.sum(self.traction**2, axis=-1) + dp**2))

    @cached_property
    def load_rate(self) -> np.ndarray:
        """d load / dt (T, 2, 63), N/s (second-order central differences, one-sided at the ends)."""
        if self.frames < 2:
            return _readonly(np.zeros_like(self.load))
        return _readonly(np.gradient(self.load, self.t, axis=0))

    @cached_property
    def time_since_change(self) -> np.ndarray:
        """Time since the sign of the pad's total load rate (or the contact phase) last changed, (T, 2, 1) s."""
        if self.frames < 2:
            return _readonly(np.zeros((self.frames, PADS, 1)))
        rate = self.load_rate.sum(axis=-1)  # (T, 2)
        tol = RATE_DEADBAND * np.abs(rate).max(axis=0, keepdims=True)
        sign = np.where(np.abs(rate) > tol, np.sign(rate), 0.0)
        event = np.zeros_like(sign, dtype=bool)
        event[0] = True
        event[1:] = (sign[1:] != sign[:-1]) | (self.phase[1:] != self.phase[:-1])[:, None]
        last = np.maximum.accumulate(np.where(event, self.t[:, None], -np.inf), axis=0)
        return _readonly((self.t[:, None] - last)[..., None])

    def pad_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Per pad total tangential force vector (T, 2, 2) N and total normal force (T, 2) N (preload included)."""
        return self.traction.sum(axis=-2), self.pressure.sum(axis=-1)

    def shear_ratio(self, mu: float) -> np.ndarray:
        """Per pad F_t / (mu F_n), (T, 2, 1); inf where F_n <= 0 carries shear, 0 where there is no shear."""
        ft_vec, fn = self.pad_forces()
        ft = np.linalg.norm(ft_vec, axis=-1)
        cap = mu * fn
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(cap > 0, ft / np.where(cap > 0, cap, 1.0), np.where(ft > 0, np.inf, 0.0))
        return ratio[..., None]

    # --- geometry ------------------------------------------------------------------------------
    @property
    def marker_row(self) -> np.ndarray:
        return marker_row_col()[0]

    @property
    def marker_col(self) -> np.ndarray:
        return marker_row_col()[1]

    @cached_property
    def contact_weight(self) -> np.ndarray:
        """Positive part of the pressure (T, 2, 63): the contact patch is where it is > 0."""
        return _readonly(np.maximum(self.pressure, 0.0))

    @cached_property
    def contact_centre(self) -> np.ndarray:
        """Pressure-weighted centre of each pad's contact patch (T, 2, 2) m in pad axes; pad centre if no contact."""
        w = self.contact_weight
        total = w.sum(axis=-1, keepdims=True)
        centre = np.einsum("tsm,mk->tsk", w, marker_grid()) / np.where(total > 0, total, 1.0)
        return _readonly(np.where(total > 0, centre, 0.0))

    @cached_property
    def contact_offset(self) -> np.ndarray:
        """Marker position relative to the contact centre (T, 2, 63, 2) m."""
        return _readonly(marker_grid()[None, None] - self.contact_centre[:, :, None, :])

    @cached_property
    def contact_distance(self) -> np.ndarray:
        """Distance of each marker from its pad's contact centre (T, 2, 63) m."""
        return _readonly(np.linalg.norm(self.contact_offset, axis=-1))

    @cached_property
    def contact_radius(self) -> np.ndarray:
        """Radius of each pad's contact patch (T, 2, 1) m: farthest patch marker + half a pitch; 0 if none."""
        inside = self.contact_weight > 0
        far = np.where(inside, self.contact_distance, -np.inf).max(axis=-1, keepdims=True)
        return _readonly(np.where(np.isfinite(far), far + PITCH / 2, 0.0))


def covariates(state: SensorState, mu: float = 1.0) -> dict[str, np.ndarray]:
    """All covariates of docs/design.md 8 broadcast to (T, 2, 63), keyed by `COVARIATE_NAMES`."""
    shape = (state.frames, PADS, MARKERS)
    raw: dict[str, Any] = {
        "load": state.load,
        "shear_ratio": state.shear_ratio(mu),
        "load_rate": state.load_rate,
        "time_since_change": state.time_since_change,
        "session_time": state.session_time[:, None, None],
        "marker_row": state.marker_row,
        "marker_col": state.marker_col,
        "contact_distance": state.contact_distance,
    }
    return {name: np.broadcast_to(np.asarray(raw[name], dtype=float), shape) for name in COVARIATE_NAMES}


# --- filters -------------------------------------------------------------------------------------
