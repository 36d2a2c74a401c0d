"""Sensor response of the two GelSight-Mini pads: loads -> marker field (u_x, u_y, e).

Pipeline of one episode (docs/design.md 5.3):

    base linear model  u = tau / k_t, e = p / k_n          (pads.PadModel.markers_from_loads)
    -> gel-level effects, in list order                     (physics of the elastomer)
    -> post-processing filters of the paper's appendix       (spatial Gaussian, Savitzky-Golay, phase smoothing)
    -> camera-level effects, in list order                  (gain, drift, noise of the marker tracking)

`SensorState` holds the inputs of one episode and the covariates the diagnose stage bins residuals by
(docs/design.md 8); they are computed once, cached and read-only. No I/O here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.ndimage import gaussian_filter
from scipy.signal import savgol_filter

from physics.pads import COLS, MARKERS, PADS, PITCH, ROWS, PadModel, marker_grid, marker_row_col
from schemas.params.sensor import FilterParams

if TYPE_CHECKING:
    from physics.effects.base import EffectChain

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


#: the filters' defaults are the params section's (schemas/params/sensor.py), stated once there
_FILTERS = FilterParams()
#: what a state reads of an episode besides its clocks, pad and generator
LOAD_FIELDS = ("pressure", "traction", "slip_velocity", "phase")


def deformation_loads(pad: PadModel, delta: np.ndarray, delta_dot: np.ndarray,
                      phase: np.ndarray) -> dict[str, np.ndarray]:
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
    def of_episode(cls, t: np.ndarray, session_time: np.ndarray, loads: Mapping[str, np.ndarray], pad: PadModel,
                   rng: np.random.Generator) -> SensorState:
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
@dataclass(frozen=True)
class FilterConfig:
    """Post-processing of the paper's appendix ("Tactile filtering and smoothing parameters").

    spatial_sigma: Gaussian sigma in marker units (0 disables); savgol_window: odd window in frames
    (0 disables), clipped to the episode length; savgol_order: polynomial order; phase_smoothing: the
    pre/post-contact linear ramps.
    """

    spatial_sigma: float = _FILTERS.spatial_sigma
    savgol_window: int = _FILTERS.savgol_window
    savgol_order: int = _FILTERS.savgol_order
    phase_smoothing: bool = _FILTERS.phase_smoothing

    def __post_init__(self) -> None:
        if self.spatial_sigma < 0:
            raise ValueError(f"FilterConfig.spatial_sigma: expected >= 0 (markers), found {self.spatial_sigma}")
        if self.savgol_window < 0 or (self.savgol_window and self.savgol_window % 2 == 0):
            raise ValueError(f"FilterConfig.savgol_window: expected 0 or an odd count, found {self.savgol_window}")
        if self.savgol_window and not 0 <= self.savgol_order < self.savgol_window:
            raise ValueError(
                f"FilterConfig.savgol_order: expected 0 <= order < window ({self.savgol_window}), "
                f"found {self.savgol_order}"
            )

    @classmethod
    def off(cls) -> FilterConfig:
        return cls(spatial_sigma=0.0, savgol_window=0, phase_smoothing=False)


def spatial_filter(markers: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian over each pad's 7 x 9 grid, per channel (mode 'nearest'); markers (T, 2, 63, C)."""
    if sigma <= 0:
        return markers.copy()
    t, pads, _, ch = markers.shape
    grid = markers.reshape(t, pads, ROWS, COLS, ch)
    out = gaussian_filter(grid, sigma=(0, 0, sigma, sigma, 0), mode="nearest")
    return out.reshape(markers.shape)


def temporal_filter(markers: np.ndarray, window: int, order: int) -> np.ndarray:
    """Savitzky-Golay along time (mode 'interp'); window clipped to the largest odd count <= T."""
    n = markers.shape[0]
    w = min(window, n if n % 2 else n - 1)
    if window <= 0 or w <= order:
        return markers.copy()
    return savgol_filter(markers, window_length=w, polyorder=order, axis=0, mode="interp")


def _ramp(frac: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """start + frac (end - start), frac (n,) broadcast over the trailing marker/channel axes."""
    f = frac.reshape(-1, *([1] * start.ndim))
    return start + f * (end - start)


def phase_smoothing(markers: np.ndarray, t: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Replace the non-contact segments by linear ramps in time between the segment median and the boundary.

    Approach (frames before the first contact frame i0): ramp from the segment median at t_0 to the value at
    i0. Lift (frames after the last contact frame i1): ramp from the value at i1 to the segment median at the
    last frame. No-op without contact frames.
    """
    out = markers.copy()
    contact = np.flatnonzero(phase == PHASE_CONTACT)
    if contact.size == 0:
        return out
    i0, i1 = int(contact[0]), int(contact[-1])
    if i0 > 0:
        med = np.median(markers[:i0], axis=0)
        out[:i0] = _ramp((t[:i0] - t[0]) / (t[i0] - t[0]), med, markers[i0])
    if i1 < len(t) - 1:
        med = np.median(markers[i1 + 1 :], axis=0)
        out[i1 + 1 :] = _ramp((t[i1 + 1 :] - t[i1]) / (t[-1] - t[i1]), markers[i1], med)
    return out


def apply_filters(markers: np.ndarray, state: SensorState, config: FilterConfig) -> np.ndarray:
    """Spatial Gaussian -> Savitzky-Golay -> contact-phase smoothing; each stage off when disabled."""
    out = spatial_filter(markers, config.spatial_sigma)
    out = temporal_filter(out, config.savgol_window, config.savgol_order)
    if config.phase_smoothing:
        out = phase_smoothing(out, state.t, state.phase)
    return out


# --- response ------------------------------------------------------------------------------------
def apply_level(
    field: np.ndarray, state: SensorState, effects: EffectChain, level: str
) -> np.ndarray:
    """`field` through the effects of one level ("gel" or "camera"), in list order; others are skipped."""
    for effect, params in effects:
        if effect.level != level:
            continue
        if not isinstance(params, effect.Params):
            raise TypeError(f"effect {effect.name!r}: params must be {effect.Params.__name__}, found {type(params)}")
        out = np.asarray(effect.apply(field, state, params), dtype=float)
        if out.shape != field.shape:
            raise ValueError(f"effect {effect.name!r} returned shape {out.shape}, expected {field.shape}")
        field = out
    return field


def gel_response(state: SensorState, effects: EffectChain = ()) -> np.ndarray:
    """The gel's field (T, 2, 63, 3) before any post-processing: base model -> gel effects."""
    markers = state.pad.markers_from_loads(state.pressure, state.traction)
    return apply_level(markers, state, effects, "gel")


def observed_response(
    gel_field: np.ndarray,
    state: SensorState,
    effects: EffectChain = (),
    filters: FilterConfig | None = None,
) -> np.ndarray:
    """What is reported from a gel field: filters -> camera effects (the second half of `respond`)."""
    filters = FilterConfig() if filters is None else filters
    return apply_level(apply_filters(gel_field, state, filters), state, effects, "camera")


def respond(
    state: SensorState,
    effects: EffectChain = (),
    filters: FilterConfig | None = None,
) -> np.ndarray:
    """Marker field (T, 2, 63, 3): base model -> gel effects -> filters -> camera effects."""
    return observed_response(gel_response(state, effects), state, effects, filters)


def tactile_wrench(markers: np.ndarray, pad: PadModel) -> np.ndarray:
    """Grasp wrench (..., 6) a rig infers from a marker field by the inverse linear model."""
    return pad.wrench_from_loads(*pad.loads_from_markers(markers))


def respond_with_wrench(state: SensorState, effects: EffectChain = (),
                        filters: FilterConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The marker field of `respond` and the grasp wrench a rig infers from it: the tactile and replay
    stages' per-episode work (module level, so a dask worker can run it)."""
    markers = respond(state, effects, filters)
    return markers, tactile_wrench(markers, state.pad)
