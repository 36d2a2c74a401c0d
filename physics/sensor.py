"""Sensor response of the two GelSight-Mini pads: loads -> marker field (u_x, u_y, e).

Pipeline of one episode (docs/design.md 5.3):

    base linear model  u = tau / k_t, e = p / k_n          (pads.PadModel.markers_from_loads)
    -> gel-level effects, in list order                     (physics of the elastomer)
    -> post-processing filters of the paper's appendix       (spatial Gaussian, Savitzky-Golay, phase smoothing)
    -> camera-level effects, in list order                  (gain, drift, noise of the marker tracking)

Its input, `SensorState` (the episode's loads and the covariates diagnose bins residuals by), is
physics/sensor_state.py's. No I/O here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter
from scipy.signal import savgol_filter

from physics.effects.base import EffectChain
from physics.pads import COLS, ROWS, PadModel
from physics.sensor_state import PHASE_CONTACT, SensorState
from schemas.params.sensor import FilterParams

#: the filters' defaults are the params section's (schemas/params/sensor.py), stated once there
_FILTERS = FilterParams()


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
def apply_level(field: np.ndarray, state: SensorState, effects: EffectChain, level: str) -> np.ndarray:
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


def respond_with_wrench(
    state: SensorState, effects: EffectChain = (), filters: FilterConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The marker field of `respond` and the grasp wrench a rig infers from it: the tactile and replay
    stages' per-episode work (module level, so a dask worker can run it)."""
    markers = respond(state, effects, filters)
    return markers, tactile_wrench(markers, state.pad)
