"""Camera and marker-tracking effects: calibration gain, slow drift, tracking noise and dropouts."""

from __future__ import annotations

import numpy as np

from physics.effects.base import Effect, EffectParams, param
from physics.sensor_state import SensorState


class Gain(Effect):
    """Camera gain, anisotropy and rotation: (u_x, u_y) <- diag(s_x, s_y) R(theta) (u_x, u_y), e <- s_z e."""

    name = "gain"
    level = "camera"
    signature = "residual proportional to the displacement, with a fixed scale and direction"
    covariates = ("load",)
    channel_scales = ("s_x", "s_y", "s_z")

    class Params(EffectParams):
        s_x: float = param(1.0, 0.2, 5.0, "1", "gain on u_x")
        s_y: float = param(1.0, 0.2, 5.0, "1", "gain on u_y")
        s_z: float = param(1.0, 0.2, 5.0, "1", "gain on the depth")
        theta: float = param(0.0, -0.5, 0.5, "rad", "rotation of the camera about the pad normal")

    @staticmethod
    def matrix(params: Params) -> np.ndarray:
        c, s = np.cos(params.theta), np.sin(params.theta)
        return np.diag([params.s_x, params.s_y]) @ np.array([[c, -s], [s, c]])

    def apply(self, field: np.ndarray, state: SensorState, params: Params) -> np.ndarray:
        out = np.empty_like(field)
        out[..., :2] = field[..., :2] @ self.matrix(params).T
        out[..., 2] = params.s_z * field[..., 2]
        return out


class Drift(Effect):
    """Slow drift over the session: u <- (1 + a t_s) u + t_s (b_x, b_y, b_z), t_s the session time."""

    name = "drift"
    level = "camera"
    signature = "residual grows linearly with session time"
    covariates = ("session_time",)

    class Params(EffectParams):
        gain_rate: float = param(1e-5, -1e-4, 1e-4, "1/s", "relative gain change per second of session (a)")
        offset_rate_x: float = param(0.0, -1e-6, 1e-6, "m/s", "offset drift of u_x (b_x)")
        offset_rate_y: float = param(0.0, -1e-6, 1e-6, "m/s", "offset drift of u_y (b_y)")
        offset_rate_z: float = param(0.0, -1e-6, 1e-6, "m/s", "offset drift of the depth (b_z)")

    def apply(self, field: np.ndarray, state: SensorState, params: Params) -> np.ndarray:
        ts = state.session_time[:, None, None, None]
        b = np.array([params.offset_rate_x, params.offset_rate_y, params.offset_rate_z])
        return (1.0 + params.gain_rate * ts) * field + ts * b


class Noise(Effect):
    """Tracking noise and dropouts, drawn from state.rng (normal draws first, then the dropout draws).

    out = u + sigma N(0, 1) on every channel; with probability p a marker's tracking drops out in a frame
    and it repeats its previous reported value (a run of dropouts holds the last good value; the first
    frame never drops).
    """

    name = "noise"
    level = "camera"
    signature = "nothing: the measurement floor"
    covariates = ()

    class Params(EffectParams):
        sigma: float = param(2e-5, 0.0, 1e-3, "m", "standard deviation of the tracking noise")
        dropout: float = param(0.01, 0.0, 0.5, "1", "probability that a marker drops out in a frame")

    def apply(self, field: np.ndarray, state: SensorState, params: Params) -> np.ndarray:
        noisy = field + params.sigma * state.rng.standard_normal(field.shape)
        drop = state.rng.random(field.shape[:-1]) < params.dropout
        drop[0] = False
        frame = np.arange(field.shape[0]).reshape(-1, *([1] * (drop.ndim - 1)))
        source = np.maximum.accumulate(np.where(drop, 0, frame), axis=0)  # last frame that did not drop
        return np.take_along_axis(noisy, source[..., None], axis=0)
