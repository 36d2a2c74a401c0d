"""Stage `calibrate`: the scale between the rig's tactile wrench and the known applied wrench."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from physics.calibration import fit_scale, loading_unloading_gap, settled_frames
from physics.pads import PadModel
from physics.sensor import tactile_wrench
from pipeline.context import StageContext
from pipeline.errors import UserError
from schemas.params import CalibrateParams

#: the scale corrects the rig's nominal sensor model (a camera gain, a stiffer gel batch); one outside a
#: factor 10 either way means the model or the recording's units are wrong, not a gain to calibrate
SCALE_RANGE = (0.1, 10.0)
#: the change of the tactile wrench must explain the weights: below this the fit is noise
MIN_R2 = 0.5


def check_fit(scale: float, r2: float) -> None:
    """A calibration whose sign, size or fit is implausible stops here: downstream it would flip or
    rescale every label with exit 0."""
    lo, hi = SCALE_RANGE
    if not math.isfinite(scale) or scale <= 0:
        raise UserError(f"calibrate: scale: expected a positive scale (tactile and applied wrench of the same sign), found "
                        f"{scale:.4g} (r² {r2:.4g}); check the sign convention of calibration.applied_wrench")
    if not lo <= scale <= hi:
        raise UserError(f"calibrate: scale: expected {lo} ≤ scale ≤ {hi} (a gain on the nominal sensor model), found "
                        f"{scale:.4g}; check calibration.attrs.sensor_model and the units of the markers")
    if not (math.isfinite(r2) and r2 >= MIN_R2):
        raise UserError(f"calibrate: fit.r2: expected ≥ {MIN_R2} (the tactile change explains the weights), found {r2:.4g}")


def fit_calibration(arrays: Mapping[str, np.ndarray], attrs: Mapping[str, Any], settle_fraction: float,
                    force_only: bool, where: str = "calibrate") -> dict[str, Any]:
    """calibration.json's content from a calibration recording's arrays and attrs (the format's names);
    `scf predict` fits a recording's own scale with it when no calibration.json is given."""
    model = attrs["sensor_model"]
    pad = PadModel.nominal(model["k_t"], model["k_n"], float(attrs["block"]["grasp_half_gap"]))
    w_tac = tactile_wrench(arrays["markers"], pad)
    load, loading = arrays["load_mass"], arrays["loading"]
    ref = w_tac[load == 0].mean(axis=0)
    use = settled_frames(loading, settle_fraction)
    try:
        fit = fit_scale(w_tac[use], arrays["applied_wrench"][use], unloaded=load[use] == 0, force_only=force_only)
    except ValueError as exc:
        raise UserError(f"{where}: the calibration recording cannot be fitted: {exc}") from None
    check_fit(fit.scale, fit.r2)
    return {
        "scale": fit.scale,
        "gain": 1.0 / fit.scale,
        "fit": fit.to_dict(),
        "unloaded_reference": ref.tolist(),
        "loading_unloading_gap": loading_unloading_gap(w_tac[:, 2], load, loading, fit.scale),
    }


def run(ctx: StageContext) -> None:
    rec = ctx.read("calibration_recording")
    arrays = {k: rec.numpy(k) for k in ("markers", "load_mass", "loading", "applied_wrench")}
    ctx.write_json("calibration", fit_calibration(arrays, rec.attrs, ctx.section_as(CalibrateParams).settle_fraction, ctx.section_as(CalibrateParams).force_only,
                                                  where=ctx.stage.name))
