"""Stage `calibrate`: the scale between the rig's tactile wrench and the known applied wrench."""

from __future__ import annotations

from physics.calibration import fit_scale, loading_unloading_gap, settled_frames
from physics.pads import PadModel
from physics.sensor import tactile_wrench
from pipeline.context import StageContext
from pipeline.errors import UserError


def run(ctx: StageContext) -> None:
    rec = ctx.read("calibration_recording")
    model = rec.attrs["sensor_model"]
    pad = PadModel.nominal(model["k_t"], model["k_n"], float(rec.attrs["block"]["grasp_half_gap"]))
    w_tac = tactile_wrench(rec.numpy("markers"), pad)
    load, loading = rec.numpy("load_mass"), rec.numpy("loading")
    ref = w_tac[load == 0].mean(axis=0)
    use = settled_frames(loading, ctx.section.settle_fraction)
    try:
        fit = fit_scale(w_tac[use], rec.numpy("applied_wrench")[use], unloaded=load[use] == 0,
                        force_only=ctx.section.force_only)
    except ValueError as exc:
        raise UserError(f"{ctx.stage.name}: the calibration recording cannot be fitted: {exc}") from None
    ctx.write_json("calibration", {
        "scale": fit.scale,
        "gain": 1.0 / fit.scale,
        "fit": fit.to_dict(),
        "unloaded_reference": ref.tolist(),
        "loading_unloading_gap": loading_unloading_gap(w_tac[:, 2], load, loading, fit.scale),
    })
