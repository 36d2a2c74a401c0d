"""Stage `calibrate`: the scale between the rig's tactile wrench and the known applied wrench
(physics/calibration.py)."""

from __future__ import annotations

from physics.calibration import CalibrationError, fit_calibration
from pipeline.context import StageContext
from pipeline.errors import UserError
from schemas.params import CalibrateParams


def run(ctx: StageContext) -> None:
    p = ctx.section_as(CalibrateParams)
    rec = ctx.read("calibration_recording")
    arrays = {k: rec.numpy(k) for k in ("markers", "load_mass", "loading", "applied_wrench")}
    try:
        calibration = fit_calibration(arrays, rec.attrs, p.settle_fraction, p.force_only, where=ctx.stage.name)
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
    ctx.write_json("calibration", calibration)
