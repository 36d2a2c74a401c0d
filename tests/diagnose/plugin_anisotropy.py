"""Test plugin: an effect outside the library (load-dependent shear anisotropy).

Loaded with `physics.effects.load_plugins(["tests.diagnose.plugin_anisotropy"])`. The hidden-world
generator in `tests/diagnose/hidden.py` has its own implementation of the same physics.
"""

from __future__ import annotations

import numpy as np

from physics.effects.base import Effect, EffectParams, param


class LoadAnisotropy(Effect):
    """Load-dependent anisotropy: u_x <- u_x (1 + k L), u_y <- u_y / (1 + k L), L the marker's load magnitude."""

    name = "load-anisotropy"
    level = "gel"
    signature = "shear residual grows with the marker's load, positive along e1 and negative along e2"
    covariates = ("load",)

    class Params(EffectParams):
        k: float = param(0.0, 0.0, 500.0, "1/N", "growth of the e1 shear gain per newton of marker load")

    def apply(self, field, state, params):
        out = field.copy()
        factor = 1.0 + params.k * np.asarray(state.load)  # (T, 2, 63)
        out[..., 0] = field[..., 0] * factor
        out[..., 1] = field[..., 1] / factor
        return out
