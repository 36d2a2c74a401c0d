"""Stage `calibrate`: the scale between the rig's tactile wrench and the known applied wrench
(physics/calibration.py)."""

from __future__ import annotations

from physics.calibration import CalibrationError, fit_calibration
from pipeline.context import StageContext
from pipeline.errors import UserError, warn
from schemas.params import CalibrateParams


def run(ctx: StageContext) -> None:
    p = ctx.section_as(CalibrateParams)
    rec = ctx.read("calibration_recording")
    arrays = {k: rec.numpy(k) for k in ("markers", "load_mass", "loading", "applied_wrench", "pose_index") if k in rec}
    try:
        calibration = fit_calibration(arrays, rec.attrs, p.settle_fraction, p.force_only, where=ctx.stage.name)
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
    if calibration["model"] == "scalar":
        warn(
            "calibrate: a format-1 session (weights along one axis): only the scalar is fitted, so the SOCP labels "
            "keep the sensor's per-pad and per-axis gain errors (docs/measurement-format.md, calibration format 2)"
        )
    ctx.write_json("calibration", calibration)
