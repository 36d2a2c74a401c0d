"""Bulk elastomer effects that act marker by marker: stiffening, viscoelastic relaxation, hysteresis."""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter, lfilter_zi

from physics.effects.base import Effect, EffectParams, param
from physics.sensor_state import SensorState


def rest_depth(field: np.ndarray) -> np.ndarray:
    """Depth of the first frame (1, 2, 63): the preloaded rest state that effects leave in place."""
    return field[:1, ..., 2]


class Stiffening(Effect):
    """Strain stiffening of the gel: displacement saturates with load.

    shear:  u <- u_max tanh(|u| / u_max) u/|u|  (on the magnitude, so the direction is kept)
    depth:  e <- e_0 + e_max tanh((e - e_0) / e_max), e_0 the first frame's (preload) depth.
    Linear for |u| << u_max, monotone, and |u| < u_max always.
    """

    name = "stiffening"
    level = "gel"
    signature = "residual grows with load magnitude, negative (sub-linear) at large loads"
    covariates = ("load",)

    class Params(EffectParams):
        u_max: float = param(2e-3, 1e-5, 5e-2, "m", "shear displacement the gel saturates at")
        e_max: float = param(2e-3, 1e-5, 5e-2, "m", "depth change the gel saturates at")

    def apply(self, field: np.ndarray, state: SensorState, params: Params) -> np.ndarray:
        out = field.copy()
        mag = np.linalg.norm(field[..., :2], axis=-1, keepdims=True)
        safe = np.where(mag > 0, mag, 1.0)
        out[..., :2] *= np.where(mag > 0, params.u_max * np.tanh(mag / params.u_max) / safe, 1.0)
        e0 = rest_depth(field)
        out[..., 2] = e0 + params.e_max * np.tanh((field[..., 2] - e0) / params.e_max)
        return out


def first_order_lowpass(x: np.ndarray, t: np.ndarray, tau: float) -> np.ndarray:
    """Exact solution of tau dy/dt = x - y along axis 0 for x linear between samples, y_0 = x_0.

    y_k = a y_{k-1} + (1 - b) x_k + (b - a) x_{k-1},  a = exp(-h/tau),  b = tau (1 - a) / h,  h = t_k - t_{k-1}.
    Uniform t: one lfilter call; otherwise the same recursion stepped in time, vectorized over markers.
    """
    if len(t) < 2:
        return x.copy()
    h = np.diff(t)
    one_minus_a = -np.expm1(-h / tau)
    a = 1.0 - one_minus_a
    b = tau * one_minus_a / h
    if np.allclose(h, h[0], rtol=1e-9, atol=0.0):
        num, den = [1.0 - b[0], b[0] - a[0]], [1.0, -a[0]]
        zi = lfilter_zi(num, den).reshape(1, *([1] * (x.ndim - 1))) * x[:1]
        return lfilter(num, den, x, axis=0, zi=zi)[0]
    y = np.empty_like(x)
    y[0] = x[0]
    for k in range(1, len(t)):
        y[k] = a[k - 1] * y[k - 1] + (1.0 - b[k - 1]) * x[k] + (b[k - 1] - a[k - 1]) * x[k - 1]
    return y


class Viscoelastic(Effect):
    """Standard linear solid: a fraction g of the response follows the load with time constant tau_r.

    u = (1 - g) u_inst + g LP_tau_r(u_inst), LP the first-order low-pass (exact for piecewise-linear input,
    starting relaxed at the first frame), on all three channels. After a load step the field approaches
    its new value as exp(-t / tau_r).
    """

    name = "viscoelastic"
    level = "gel"
    signature = "residual decays exponentially with time since the load last changed"
    covariates = ("time_since_change",)

    class Params(EffectParams):
        g: float = param(0.3, 0.0, 1.0, "1", "relaxing fraction of the response")
        tau_r: float = param(0.5, 1e-3, 10.0, "s", "relaxation time constant")

    def apply(self, field: np.ndarray, state: SensorState, params: Params) -> np.ndarray:
        slow = first_order_lowpass(field, state.t, params.tau_r)
        return (1.0 - params.g) * field + params.g * slow


class Hysteresis(Effect):
    """Rate-dependent Kelvin-Voigt lag: u <- u - c du/dt (all channels; du/dt by np.gradient over t).

    Loading and unloading branches separate by 2 c |du/dt|, so the residual's sign follows dF/dt.
    """

    name = "hysteresis"
    level = "gel"
    signature = "residual sign follows the sign of dF/dt (loading vs unloading), size follows the rate"
    covariates = ("load_rate",)

    class Params(EffectParams):
        c: float = param(0.02, 0.0, 1.0, "s", "lag time (damping / stiffness)")

    def apply(self, field: np.ndarray, state: SensorState, params: Params) -> np.ndarray:
        if field.shape[0] < 2:
            return field.copy()
        return field - params.c * np.gradient(field, state.t, axis=0)
