"""Effects that depend on where a marker sits on the pad: partial slip, coupling, dilation, edge clamping."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from physics.effects.base import Effect, EffectParams, param
from physics.effects.material import rest_depth
from physics.pads import COLS, PITCH, ROWS, marker_grid, marker_row_col
from physics.sensor_state import SensorState


class PartialSlip(Effect):
    """Cattaneo-Mindlin partial slip.

    Per pad and frame: contact patch = markers with p > 0, centre = pressure-weighted centre, radius a =
    farthest patch marker + half a pitch; stick radius c = a (1 - F_t / (mu F_n))^(1/3) (F_t = |sum tau|,
    F_n = sum p, ratio clipped to [0, 1]). Patch markers with r >= c slip: their shear is set to the
    friction limit mu p / k_t along the pad's net shear direction F_t/|F_t|. Depth is unchanged.
    At F_t = 0 nothing slips; at F_t >= mu F_n every loaded marker slips.
    """

    name = "partial-slip"
    level = "gel"
    signature = "shear residual grows with F_t/(mu F_n), first at markers far from the contact centre"
    covariates = ("shear_ratio", "contact_distance")

    class Params(EffectParams):
        mu: float = param(0.8, 0.05, 3.0, "1", "friction coefficient between gel and tool")

    def apply(self, field: np.ndarray, state: SensorState, params: Params) -> np.ndarray:
        ratio = np.clip(state.shear_ratio(params.mu), 0.0, 1.0)  # (T, 2, 1)
        stick = state.contact_radius * np.cbrt(1.0 - ratio)
        slip = (state.contact_weight > 0) & (state.contact_distance >= stick)  # (T, 2, 63)
        ft, _ = state.pad_forces()
        norm = np.linalg.norm(ft, axis=-1, keepdims=True)
        direction = np.where(norm > 0, ft / np.where(norm > 0, norm, 1.0), 0.0)  # (T, 2, 2)
        limit = params.mu * state.contact_weight / state.pad.k_t  # (T, 2, 63)
        out = field.copy()
        out[..., :2] = np.where(slip[..., None], limit[..., None] * direction[:, :, None, :], field[..., :2])
        return out


@lru_cache(maxsize=32)
def coupling_kernel(ell: float) -> np.ndarray:
    """(63, 63) row-stochastic kernel K_ij ∝ exp(-r_ij/ell)/r_ij over one pad's grid, K_ii = 0.

    Each row is normalised to sum 1 over the markers that exist, so a uniform field stays uniform up to
    the edges (edge attenuation is edge-clamp's signature, not coupling's).
    """
    xy = marker_grid()
    r = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
    off = r > 0
    k = np.where(off, np.exp(-r / ell) / np.where(off, r, 1.0), 0.0)
    k /= k.sum(axis=1, keepdims=True)
    k.flags.writeable = False
    return k


class Coupling(Effect):
    """Spatial coupling through the elastomer: u <- (1 - w) u + w (K_ell * u), per pad, all channels.

    K_ell ∝ exp(-r/ell)/r over the grid without the r = 0 term, rows normalised to sum 1: a loaded marker
    drags its neighbours, so markers outside the contact patch move, less with distance.
    """

    name = "coupling"
    level = "gel"
    signature = "residual at markers outside the contact patch, decaying with distance from it"
    covariates = ("contact_distance",)

    class Params(EffectParams):
        w: float = param(0.3, 0.0, 1.0, "1", "weight of the coupled (neighbour) part")
        ell: float = param(2e-3, 2e-4, 2e-2, "m", "coupling length")

    def apply(self, field: np.ndarray, state: SensorState, params: Params) -> np.ndarray:
        smeared = np.matmul(coupling_kernel(float(params.ell)), field)  # (63, 63) @ (T, 2, 63, 3) over markers
        return (1.0 - params.w) * field + params.w * smeared


class Dilation(Effect):
    """Poisson dilation: pressing in pushes gel outward from the contact centre.

    u += nu_eff (p - p_rest) / k_t * (1 - exp(-r/ell_d)) r_hat, r and r_hat the distance and unit vector
    from the pad's pressure-weighted contact centre, p_rest the first frame's pressure. The radial
    profile vanishes at the centre (where r_hat is undefined). Depth unchanged; linear in p - p_rest.
    """

    name = "dilation"
    level = "gel"
    signature = "radial shear residual proportional to the normal-load increase, visible with no shear"
    covariates = ("load", "shear_ratio", "contact_distance")

    class Params(EffectParams):
        nu_eff: float = param(0.2, 0.0, 1.0, "1", "effective Poisson coupling of normal load to radial shear")
        ell_d: float = param(2e-3, 1e-4, 2e-2, "m", "radial length over which the dilation builds up")

    def apply(self, field: np.ndarray, state: SensorState, params: Params) -> np.ndarray:
        offset, r = state.contact_offset, state.contact_distance
        r_hat = np.where(r[..., None] > 0, offset / np.where(r > 0, r, 1.0)[..., None], 0.0)
        profile = -np.expm1(-r / params.ell_d)
        size = params.nu_eff * (state.pressure - state.rest_pressure) / state.pad.k_t * profile
        out = field.copy()
        out[..., :2] += size[..., None] * r_hat
        return out


def edge_distance() -> np.ndarray:
    """Distance of each marker to the nearest grid edge plus half a pitch, (63,) m."""
    row, col = marker_row_col()
    steps = np.minimum.reduce([row, ROWS - 1 - row, col, COLS - 1 - col])
    return steps * PITCH + PITCH / 2


class EdgeClamp(Effect):
    """The frame clamps the gel's border: u <- u (1 - exp(-d_edge/ell_b)) on shear and on depth change.

    d_edge is the marker's distance to the nearest grid edge + half a pitch; depth is clamped relative to
    the first frame's (preload) depth, which stays.
    """

    name = "edge-clamp"
    level = "gel"
    signature = "residual largest on the outer rows and columns, vanishing towards the centre"
    covariates = ("marker_row", "marker_col")

    class Params(EffectParams):
        ell_b: float = param(1e-3, 1e-4, 2e-2, "m", "clamping boundary-layer length")

    def apply(self, field: np.ndarray, state: SensorState, params: Params) -> np.ndarray:
        factor = -np.expm1(-edge_distance() / params.ell_b)[:, None]  # (63, 1)
        base = np.zeros_like(field)  # what the clamp pulls towards: no shear, the rest depth
        base[..., 2] = rest_depth(field)
        return base + (field - base) * factor
