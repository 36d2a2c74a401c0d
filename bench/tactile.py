"""tactile: frames per second per core of physics.sensor.respond against the bare numpy/scipy calls.

Input: the pad loads (pressure (T, 2, 63), traction (T, 2, 63, 2)) of one simulated default episode
(the scraper's), wrapped once in a SensorState. Ours: respond(state, effects, FilterConfig()) with
  - no effects (base model -> spatial Gaussian -> Savitzky-Golay -> phase smoothing), and
  - two gel effects on, viscoelastic and coupling (physics.effects.resolve with their default params).
Raw: pad.markers_from_loads + scipy.ndimage.gaussian_filter + scipy.signal.savgol_filter with the same
parameters on the same arrays (no phase smoothing: it is our numpy, not a library call).
Per core: frames per CPU-second of the process (time.process_time), so the figure does not depend on
how many cores the process happened to get; all of these paths run on one thread.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench._common import compare, record, row

CATEGORY = "scraper"


def run() -> dict[str, Any]:
    from scipy.ndimage import gaussian_filter
    from scipy.signal import lfilter, lfilter_zi, savgol_filter

    from physics.effects import resolve
    from physics.effects.spatial import coupling_kernel
    from physics.pads import COLS, ROWS
    from physics.sensor import FilterConfig, respond
    from physics.sensor_state import SensorState

    rec = record(CATEGORY)
    state = SensorState.of_episode(rec.t, rec.t, rec.frame_arrays(), rec.pad, np.random.default_rng(0))
    frames = state.frames
    filters = FilterConfig()
    effects = resolve([{"name": "viscoelastic"}, {"name": "coupling"}])
    pressure, traction, pad = state.pressure, state.traction, state.pad
    window = min(filters.savgol_window, frames if frames % 2 else frames - 1)
    sigma = filters.spatial_sigma

    def raw() -> np.ndarray:
        m = pad.markers_from_loads(pressure, traction)
        g = gaussian_filter(m.reshape(frames, 2, ROWS, COLS, 3), sigma=(0, 0, sigma, sigma, 0), mode="nearest")
        return savgol_filter(
            g.reshape(m.shape), window_length=window, polyorder=filters.savgol_order, axis=0, mode="interp"
        )

    visc, coup = effects[0][1], effects[1][1]
    kernel = coupling_kernel(float(coup.ell))
    h = float(state.t[1] - state.t[0])
    a = float(np.exp(-h / visc.tau_r))
    b = visc.tau_r * (1.0 - a) / h
    num, den = [1.0 - b, b - a], [1.0, -a]
    zi0 = lfilter_zi(num, den)

    def raw_with_effects() -> np.ndarray:  # context only: the same two effects as bare scipy/numpy calls
        m = pad.markers_from_loads(pressure, traction)
        slow = lfilter(num, den, m, axis=0, zi=zi0.reshape(1, 1, 1, 1) * m[:1])[0]
        m = (1.0 - visc.g) * m + visc.g * slow
        m = (1.0 - coup.w) * m + coup.w * np.einsum("ij,tsjc->tsic", kernel, m)
        g = gaussian_filter(m.reshape(frames, 2, ROWS, COLS, 3), sigma=(0, 0, sigma, sigma, 0), mode="nearest")
        return savgol_filter(
            g.reshape(m.shape), window_length=window, polyorder=filters.savgol_order, axis=0, mode="interp"
        )

    t_plain, t_raw = compare(lambda: respond(state, (), filters), raw)
    t_fx, t_raw_fx = compare(lambda: respond(state, effects, filters), raw_with_effects)

    def fps(t):  # per core: frames per CPU-second (wall as a fallback if the CPU clock reads 0)
        return frames / (t.cpu if t.cpu > 0 else t.wall)

    rows = [
        row("tactile", "frames/s/core", fps(t_plain), fps(t_raw)),
        row("tactile[viscoelastic+coupling]", "frames/s/core", fps(t_fx), fps(t_raw)),  # brief: same raw
    ]
    return {
        "rows": rows,
        "episode": {"category": CATEGORY, "frames": frames},
        "filters": {
            "spatial_sigma": sigma,
            "savgol_window": filters.savgol_window,
            "savgol_order": filters.savgol_order,
            "phase_smoothing": filters.phase_smoothing,
        },
        "effects": [{"name": e.name, "params": p.model_dump()} for e, p in effects],
        "frames_per_s_wall": {
            "respond": frames / t_plain.wall,
            "respond_effects": frames / t_fx.wall,
            "raw": frames / t_raw.wall,
            "raw_with_effects": frames / t_raw_fx.wall,
        },
        "raw_with_effects_frames_per_s_per_core": fps(t_raw_fx),
        "ratio_effects_vs_raw_with_effects": fps(t_fx) / fps(t_raw_fx),
        "timing": {
            "respond": t_plain.as_dict(),
            "respond_effects": t_fx.as_dict(),
            "raw": t_raw.as_dict(),
            "raw_with_effects": t_raw_fx.as_dict(),
        },
        "note": "ratio = ours / raw frames per CPU-second; raw = markers_from_loads + gaussian_filter + savgol_filter "
        "(both rows against the same raw; the effects row therefore also pays for the effects' own work, "
        "see ratio_effects_vs_raw_with_effects for the like-for-like figure)",
    }
