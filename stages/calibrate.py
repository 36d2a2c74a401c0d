"""Stage `calibrate`: the scale between the rig's tactile wrench and the known applied wrench."""

from __future__ import annotations

from physics.calibration import fit_scale, loading_unloading_gap, settled_frames
from physics.pads import PadModel
from physics.sensor import tactile_wrench
from pipeline.context import StageContext
from pipeline.errors import UserError


def nominal_pad(sensor_model: dict, half_gap: float) -> PadModel:
    """The rig's nominal linear sensor model (what turns markers into a wrench on the rig)."""
    return PadModel(k_t=sensor_model["k_t"], k_n=sensor_model["k_n"], damping=0.0, preload=0.0, half_gap=half_gap)


def run(ctx: StageContext) -> None:
    rec = ctx.read("calibration_recording")
    pad = nominal_pad(rec.attrs["sensor_model"], float(rec.attrs["block"]["grasp_half_gap"]))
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
