"""Scalar tactile-wrench scale from a calibration recording (docs/design.md 5.7, paper appendix
"Real-World Sensor Calibration").

The rig grasps a reference block and known weights are placed on it. Per frame we have the tactile
wrench W_tac (from the markers by the inverse linear model, `physics.sensor.tactile_wrench`) and the known wrench
W_known at the gripper (G frame, about G's origin, the physics.pads convention). The fit uses the
CHANGE relative to the unloaded reference of the same recording,

    ΔW_tac = W_tac − mean(W_tac[unloaded]),   ΔW_known = W_known − mean(W_known[unloaded]),

so the block's own weight, the preload imbalance and any sensor offset cancel (the paper monitors "the
change in the total wrench"), and whether W_known includes the block's weight does not matter. The
unloaded frames only set the reference: fitted as rows they would add pure noise to Σ ΔW_tac² and pull
the scale towards 0 (errors in variables). Closed form, least squares through the origin:

    s = Σ ΔW_tac · ΔW_known / Σ ΔW_tac²,   minimizing Σ ‖s ΔW_tac − ΔW_known‖²  over loaded frames,

on the force rows by default (torques in N·m weigh ~100x less and carry the lever-arm error of where the
weight sits). R² is the uncentered one that matches a no-intercept fit: 1 − Σ res² / Σ ΔW_known².
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from physics.pads import PadModel
from physics.sensor import tactile_wrench

GRAVITY = 9.81  # m/s^2
#: the scale corrects the rig's nominal sensor model (a camera gain, a stiffer gel batch); one outside a
#: factor 10 either way means the model or the recording's units are wrong, not a gain to calibrate
SCALE_RANGE = (0.1, 10.0)
#: the change of the tactile wrench must explain the weights: below this the fit is noise
MIN_R2 = 0.5


class CalibrationError(ValueError):
    """A calibration recording that cannot be fitted, or a fit that is implausible; the message says which."""


@dataclass
class CalibrationResult:
    """scale s (W_known ≈ s W_tac); r2; rmse and max_residual over the fitted rows (N, or N and N·m);
    n_frames: loaded frames fitted; n_unloaded: reference frames; rows: 'force' or 'wrench'."""

    scale: float
    r2: float
    rmse: float
    n_frames: int
    n_unloaded: int = 0
    max_residual: float = 0.0
    rows: str = "force"

    def to_dict(self) -> dict[str, float | int | str]:
        return {k: (v if isinstance(v, str | int) else float(v)) for k, v in asdict(self).items()}


def fit_scale(
    w_tac: np.ndarray,
    w_known: np.ndarray,
    unloaded: np.ndarray,
    recording: np.ndarray | None = None,
    force_only: bool = True,
) -> CalibrationResult:
    """Fit s over frames; w_tac, w_known (F, 6); unloaded (F,) bool marks no added weight.

    recording (F,) ids: each recording gets its own unloaded reference (sensors drift between them).
    Frames with non-finite values are dropped. Raises ValueError when a recording has no unloaded
    frame or nothing is left to fit: a calibration that cannot be computed must not pass silently.
    """
    wt = np.asarray(w_tac, dtype=np.float64)
    wk = np.asarray(w_known, dtype=np.float64)
    unl = np.asarray(unloaded, dtype=bool)
    if wt.ndim != 2 or wt.shape[1] != 6 or wk.shape != wt.shape or unl.shape != wt.shape[:1]:
        raise ValueError(f"need w_tac, w_known (F, 6) and unloaded (F,); got {wt.shape}, {wk.shape}, {unl.shape}")
    rec = np.zeros(len(wt), dtype=np.int64) if recording is None else np.asarray(recording)
    ok = np.all(np.isfinite(wt), axis=1) & np.all(np.isfinite(wk), axis=1)
    wt, wk, unl, rec = wt[ok], wk[ok], unl[ok], rec[ok]
    ids, inv = np.unique(rec, return_inverse=True)
    n_ref = np.bincount(inv[unl], minlength=len(ids))
    if np.any(n_ref == 0):
        raise ValueError(f"recordings without an unloaded frame: {ids[n_ref == 0].tolist()}")
    ref_t = np.stack([np.bincount(inv[unl], wt[unl, j], len(ids)) for j in range(6)], axis=1) / n_ref[:, None]
    ref_k = np.stack([np.bincount(inv[unl], wk[unl, j], len(ids)) for j in range(6)], axis=1) / n_ref[:, None]
    cols = slice(0, 3) if force_only else slice(0, 6)
    loaded = ~unl
    x = (wt - ref_t[inv])[loaded, cols]
    y = (wk - ref_k[inv])[loaded, cols]
    sxx = float(np.sum(x * x))
    if not loaded.any() or sxx <= 0.0:
        raise ValueError("no loaded frame with a tactile change to fit")
    s = float(np.sum(x * y)) / sxx
    res = y - s * x
    syy = float(np.sum(y * y))
    return CalibrationResult(
        scale=s,
        r2=1.0 - float(np.sum(res * res)) / syy if syy > 0 else float("nan"),
        rmse=float(np.sqrt(np.mean(res * res))),
        n_frames=int(loaded.sum()),
        n_unloaded=int(unl.sum()),
        max_residual=float(np.abs(res).max()),
        rows="force" if force_only else "wrench",
    )


def loading_unloading_gap(w_z: np.ndarray, load: np.ndarray, loading: np.ndarray, scale: float) -> dict[str, object]:
    """Difference of the calibrated vertical wrench between the way up and the way down, per load level.

    The protocol visits each intermediate load twice (stacking, then unstacking); a rate-dependent or
    relaxing gel reads differently on the two visits. Relative to the weight of that load; positive when
    unloading reads higher.
    """
    rest = loading == 0
    up = np.arange(len(load)) < int(np.argmax(load))
    levels, gaps = [], []
    for m in np.unique(load[rest]):
        a, b = rest & up & (load == m), rest & ~up & (load == m)
        if m > 0 and a.any() and b.any():
            levels.append(float(m))
            gaps.append(float(scale * (w_z[b].mean() - w_z[a].mean()) / (GRAVITY * m)))
    return {"levels_kg": levels, "relative": gaps, "mean_abs_relative": float(np.mean(np.abs(gaps))) if gaps else 0.0}


def settled_frames(loading: np.ndarray, fraction: float) -> np.ndarray:
    """Rest frames past the first `fraction` of their hold: a viscoelastic gel must settle before it is read."""
    rest = np.asarray(loading) == 0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], rest.astype(np.int8), [0]])))
    mask = np.zeros(len(rest), dtype=bool)
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        mask[start + int(np.ceil(fraction * (stop - start))) : stop] = True
    return mask


def check_fit(scale: float, r2: float) -> None:
    """A calibration whose sign, size or fit is implausible stops here: downstream it would flip or
    rescale every label with exit 0."""
    lo, hi = SCALE_RANGE
    if not math.isfinite(scale) or scale <= 0:
        raise CalibrationError(
            f"calibrate: scale: expected a positive scale (tactile and applied wrench of the same sign), found "
            f"{scale:.4g} (r² {r2:.4g}); check the sign convention of calibration.applied_wrench"
        )
    if not lo <= scale <= hi:
        raise CalibrationError(
            f"calibrate: scale: expected {lo} ≤ scale ≤ {hi} (a gain on the nominal sensor model), found "
            f"{scale:.4g}; check calibration.attrs.sensor_model and the units of the markers"
        )
    if not (math.isfinite(r2) and r2 >= MIN_R2):
        raise CalibrationError(
            f"calibrate: fit.r2: expected ≥ {MIN_R2} (the tactile change explains the weights), found {r2:.4g}"
        )


def fit_calibration(
    arrays: Mapping[str, np.ndarray],
    attrs: Mapping[str, Any],
    settle_fraction: float,
    force_only: bool,
    where: str = "calibrate",
) -> dict[str, Any]:
    """calibration.json's content from a calibration recording's arrays and attrs (the format's names): the
    calibrate stage's, and `scf predict`'s fit of a recording's own scale when no calibration.json is given."""
    model = attrs["sensor_model"]
    pad = PadModel.nominal(model["k_t"], model["k_n"], float(attrs["block"]["grasp_half_gap"]))
    w_tac = tactile_wrench(arrays["markers"], pad)
    load, loading = arrays["load_mass"], arrays["loading"]
    ref = w_tac[load == 0].mean(axis=0)
    use = settled_frames(loading, settle_fraction)
    try:
        fit = fit_scale(w_tac[use], arrays["applied_wrench"][use], unloaded=load[use] == 0, force_only=force_only)
    except ValueError as exc:
        raise CalibrationError(f"{where}: the calibration recording cannot be fitted: {exc}") from None
    check_fit(fit.scale, fit.r2)
    return {
        "scale": fit.scale,
        "gain": 1.0 / fit.scale,
        "fit": fit.to_dict(),
        "unloaded_reference": ref.tolist(),
        "loading_unloading_gap": loading_unloading_gap(w_tac[:, 2], load, loading, fit.scale),
    }
