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
from typing import Any, Literal

import numpy as np

from physics.pads import PadModel
from physics.sensor import tactile_wrench

GRAVITY = 9.81  # m/s^2
#: the scale corrects the rig's nominal sensor model (a camera gain, a stiffer gel batch); one outside a
#: factor 10 either way means the model or the recording's units are wrong, not a gain to calibrate
SCALE_RANGE = (0.1, 10.0)
#: the change of the tactile wrench must explain the weights: below this the fit is noise
MIN_R2 = 0.5
#: a per-pad matrix needs loads along each of the pad's axes; past this ratio of the tactile loads' largest to
#: smallest singular value one axis is barely loaded and its column is noise (a one-leg session is ~1e3 and up)
MAX_CONDITION = 100.0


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
    cols = slice(0, 3) if force_only else slice(0, 6)
    loaded = ~unl
    x = minus_reference(wt, unl, rec)[loaded, cols]
    y = minus_reference(wk, unl, rec)[loaded, cols]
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


@dataclass
class PadMatrixFit:
    """One pad's calibration matrix A (3x3, pad axes e1, e2, n: calibrated load = A · tactile load, per marker),
    fitted by least squares over the loaded frames; r2 (uncentered), rmse and max_residual (N) of the pad's force;
    condition: the tactile loads' largest over smallest singular value (how well the session spans the pad's
    three axes); gains: A's singular values."""

    matrix: list[list[float]]
    r2: float
    rmse: float
    max_residual: float
    condition: float
    gains: list[float]
    n_frames: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def pad_forces(pressure: np.ndarray, traction: np.ndarray) -> np.ndarray:
    """Each pad's load in its own axes (..., 2, 3): the markers' summed traction along e1, e2 and pressure."""
    return np.concatenate([traction.sum(axis=-2), pressure.sum(axis=-1)[..., None]], axis=-1)


def known_pad_forces(w_known: np.ndarray, pad: PadModel) -> np.ndarray:
    """The pads' share (F, 2, 3) of known grasp wrenches (F, 6): the quasi-static deflection K⁻¹ W of the
    nominal model, read back per pad. Two pads in series split a central force evenly whatever their
    stiffness, so the nominal model's split is the rig's."""
    delta = np.linalg.solve(pad.stiffness(), np.asarray(w_known, dtype=np.float64).T).T
    return pad_forces(*PadModel.nominal(pad.k_t, pad.k_n, pad.half_gap).marker_loads(delta))


def fit_pad_matrices(tac: np.ndarray, known: np.ndarray, unloaded: np.ndarray, legs: np.ndarray) -> list[PadMatrixFit]:
    """Per pad, A minimizing Σ ‖A Δtac − Δknown‖² over loaded frames; tac, known (F, 2, 3) pad loads (N),
    changes taken from each leg's unloaded reference (as fit_scale does). Raises ValueError when a leg has no
    unloaded frame or no frame is loaded."""
    unl = np.asarray(unloaded, dtype=bool)
    loaded = ~unl
    if not loaded.any():
        raise ValueError("no loaded frame to fit")
    fits = []
    for s in range(tac.shape[1]):
        x = minus_reference(tac[:, s], unl, legs)[loaded]
        y = minus_reference(known[:, s], unl, legs)[loaded]
        at, *_ = np.linalg.lstsq(x, y, rcond=None)  # y ≈ x Aᵀ
        sv = np.linalg.svd(x, compute_uv=False)
        res = y - x @ at
        syy = float(np.sum(y * y))
        fits.append(
            PadMatrixFit(
                matrix=at.T.tolist(),
                r2=1.0 - float(np.sum(res * res)) / syy if syy > 0 else float("nan"),
                rmse=float(np.sqrt(np.mean(np.sum(res * res, axis=1)))),
                max_residual=float(np.linalg.norm(res, axis=1).max()),
                condition=float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf"),
                gains=np.linalg.svd(at, compute_uv=False).tolist(),
                n_frames=int(loaded.sum()),
            )
        )
    return fits


def check_pad_matrices(fits: list[PadMatrixFit], stage: str = "calibrate") -> None:
    """A matrix the session cannot determine, or one no gel and camera could have, stops here."""
    lo, hi = SCALE_RANGE
    for s, fit in enumerate(fits):
        where = f"{stage}: pad_matrices[{s}]"
        if not fit.condition <= MAX_CONDITION:
            raise CalibrationError(
                f"{where}.condition: expected ≤ {MAX_CONDITION:g} (loads along each of the pad's three axes), found "
                f"{fit.condition:.4g}: the session does not load the pad along every axis (record legs at several "
                "gripper orientations: calibration.pose_index, docs/measurement-format.md)"
            )
        diag = np.diag(np.asarray(fit.matrix))
        if not (np.all(diag > 0) and all(lo <= g <= hi for g in fit.gains)):
            raise CalibrationError(
                f"{where}: expected positive diagonal gains and singular values in [{lo}, {hi}], found diagonal "
                f"{np.round(diag, 4).tolist()} and singular values {np.round(fit.gains, 4).tolist()}; check the sign "
                "convention of calibration.applied_wrench and calibration.attrs.sensor_model"
            )
        if not (math.isfinite(fit.r2) and fit.r2 >= MIN_R2):
            raise CalibrationError(
                f"{where}.r2: expected ≥ {MIN_R2} (the tactile change explains the weights), found {fit.r2:.4g}"
            )


def minus_reference(values: np.ndarray, unloaded: np.ndarray, recording: np.ndarray) -> np.ndarray:
    """values (F, k) minus the mean of the unloaded frames of their own recording (or leg of a session)."""
    ids, inv = np.unique(recording, return_inverse=True)
    n_ref = np.bincount(inv[unloaded], minlength=len(ids))
    if np.any(n_ref == 0):
        raise ValueError(f"recordings without an unloaded frame: {ids[n_ref == 0].tolist()}")
    cols = values.shape[1]
    sums = np.stack([np.bincount(inv[unloaded], values[unloaded, j], len(ids)) for j in range(cols)], axis=1)
    return values - (sums / n_ref[:, None])[inv]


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


def settled_frames(loading: np.ndarray, fraction: float, legs: np.ndarray | None = None) -> np.ndarray:
    """Rest frames past the first `fraction` of their hold: a viscoelastic gel must settle before it is read.
    A new leg of the session (the gripper turned) starts a new hold."""
    rest = np.asarray(loading) == 0
    turned = np.zeros(len(rest), dtype=bool) if legs is None else np.diff(np.asarray(legs), prepend=legs[0]) != 0
    # a hold's edges: where rest starts or stops, and where a rest run crosses into the next leg
    starts = rest & (~np.concatenate([[False], rest[:-1]]) | turned)
    stops = rest & (~np.concatenate([rest[1:], [False]]) | np.concatenate([turned[1:], [False]]))
    edges = np.sort(np.concatenate([np.flatnonzero(starts), np.flatnonzero(stops) + 1]))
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
    calibrate stage's, and `scf predict`'s fit of a recording's own scale when no calibration.json is given.

    Always the scalar (`scale`: the models' tactile inputs are multiplied by it unless `train.tactile_calibration`
    is `matrix`), and the session's nominal `sensor_model`; from a format-2 session
    also each pad's matrix (`pad_matrices`, `matrix_fit`), which the wrench of the SOCP labels is calibrated by.
    `model` says which calibrates the wrench: "matrix", or "scalar" for a format-1 (one-leg) session."""
    model = attrs["sensor_model"]
    pad = PadModel.nominal(model["k_t"], model["k_n"], float(attrs["block"]["grasp_half_gap"]))
    markers = np.asarray(arrays["markers"], dtype=np.float64)
    w_tac = tactile_wrench(markers, pad)
    load, loading = arrays["load_mass"], arrays["loading"]
    multi_axis = int(attrs.get("format_version", 1)) >= 2
    legs = np.asarray(arrays["pose_index"]) if multi_axis else np.zeros(len(load), dtype=np.int8)
    first = legs == legs[0]
    ref = w_tac[first & (load == 0)].mean(axis=0)
    use = settled_frames(loading, settle_fraction, legs)
    unloaded = load[use] == 0
    applied = arrays["applied_wrench"][use]
    try:
        fit = fit_scale(w_tac[use], applied, unloaded=unloaded, recording=legs[use], force_only=force_only)
        matrices = (
            fit_pad_matrices(
                pad_forces(*pad.loads_from_markers(markers[use])), known_pad_forces(applied, pad), unloaded, legs[use]
            )
            if multi_axis
            else None
        )
    except ValueError as exc:
        raise CalibrationError(f"{where}: the calibration recording cannot be fitted: {exc}") from None
    check_fit(fit.scale, fit.r2)
    out: dict[str, Any] = {
        "model": "scalar",
        "scale": fit.scale,
        "gain": 1.0 / fit.scale,
        "fit": fit.to_dict(),
        "unloaded_reference": ref.tolist(),
        "sensor_model": {"k_t": float(model["k_t"]), "k_n": float(model["k_n"])},
        "loading_unloading_gap": loading_unloading_gap(w_tac[first, 2], load[first], loading[first], fit.scale),
    }
    if matrices is not None:
        check_pad_matrices(matrices, where)
        out.update(
            model="matrix",
            pad_matrices=[m.matrix for m in matrices],
            matrix_fit=[{k: v for k, v in m.to_dict().items() if k != "matrix"} for m in matrices],
        )
    return out


def calibrated_wrench(markers: np.ndarray, pad: PadModel, pad_matrices: np.ndarray | None, scale: float) -> np.ndarray:
    """The grasp wrench (..., 6) of a marker field through the rig's calibration: each pad's per-marker loads
    (traction e1, e2, pressure) times its matrix, then integrated as the inverse linear model does; without
    matrices (a format-1 session) the scalar times the nominal wrench."""
    if pad_matrices is None:
        return scale * tactile_wrench(markers, pad)
    cal = calibrated_loads(markers, pad, pad_matrices)
    return pad.wrench_from_loads(cal[..., 2], cal[..., :2])


def calibrated_loads(markers: np.ndarray, pad: PadModel, pad_matrices: np.ndarray) -> np.ndarray:
    """Each marker's load (..., 2, 63, 3: traction e1, e2, pressure) through its pad's calibration matrix."""
    pressure, traction = pad.loads_from_markers(np.asarray(markers, dtype=np.float64))
    loads = np.concatenate([traction, pressure[..., None]], axis=-1)
    return np.einsum("sij,...smj->...smi", np.asarray(pad_matrices, dtype=np.float64), loads)


#: how the rig's markers reach the contact-field models (`train.tactile_calibration`)
TactileCalibration = Literal["scalar", "matrix"]


@dataclass(frozen=True, eq=False)  # an ndarray field: compared by `how` and values, never hashed
class MarkerCalibration:
    """The rig's marker field in the simulator's units, as the models see it: times the scalar, or (with
    `pad_matrices`) as the simulator's nominal sensor would show each pad's calibrated loads, D⁻¹ A D m with D the
    nominal per-marker stiffness, so a weaker camera or a turned shear axis reaches the models corrected as it
    reaches the SOCP's wrench."""

    scale: float
    pad_matrices: np.ndarray | None = None  # (2, 3, 3)
    pad: PadModel | None = None  # the nominal model the matrices are relative to

    def __post_init__(self) -> None:
        if (self.pad_matrices is None) != (self.pad is None):
            raise ValueError(
                "MarkerCalibration: pad_matrices and pad come together (the nominal model they are relative to)"
            )

    @property
    def how(self) -> TactileCalibration:
        """What the markers actually go through: "matrix" only with matrices (a format-1 session has none)."""
        return "scalar" if self.pad_matrices is None else "matrix"

    def __call__(self, markers: np.ndarray) -> np.ndarray:
        markers = np.asarray(markers, dtype=np.float64)
        if self.pad_matrices is None or self.pad is None:
            return markers * self.scale
        cal = calibrated_loads(markers, self.pad, self.pad_matrices)
        return self.pad.markers_from_loads(cal[..., 2], cal[..., :2])

    @classmethod
    def of(cls, calibration: Mapping[str, Any], how: TactileCalibration) -> MarkerCalibration:
        """calibration.json's scalar, or its matrices for `how` "matrix"; a scalar session (format 1) has none and
        gives the scalar. Raises CalibrationError for matrices without the nominal model they are relative to."""
        scale = float(calibration["scale"])
        if how == "scalar" or calibration.get("model", "scalar") == "scalar":
            return cls(scale)
        model = calibration.get("sensor_model")
        stiffness = [model.get(k) for k in ("k_t", "k_n")] if isinstance(model, Mapping) else [None]
        if not all(
            isinstance(k, int | float) and not isinstance(k, bool) and math.isfinite(k) and k > 0 for k in stiffness
        ):
            raise CalibrationError(
                "real/calibration.json: sensor_model: expected the nominal model's k_t and k_n (positive N/m per "
                f"marker) the pad matrices are relative to, found {model!r}; rerun calibrate"
            )
        pad = PadModel.nominal(float(model["k_t"]), float(model["k_n"]), 0.0)
        return cls(scale, checked_pad_matrices(calibration), pad)


def checked_pad_matrices(calibration: Mapping[str, Any]) -> np.ndarray:
    """calibration.json's per-pad matrices (2, 3, 3); CalibrationError unless two finite 3x3 matrices."""
    try:
        out = np.asarray(calibration["pad_matrices"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        out = np.empty(0)
    if out.shape != (2, 3, 3) or not np.all(np.isfinite(out)):
        found = f"shape {out.shape}" if out.size else repr(calibration.get("pad_matrices"))[:80]
        raise CalibrationError(
            f"real/calibration.json: pad_matrices: expected two finite 3x3 matrices (model 'matrix'), found {found}"
        )
    return out
