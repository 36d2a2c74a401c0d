"""Stage `label-real`: pseudo ground truth for the measured frames (heuristic probability + SOCP forces)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from physics.calibration import SCALE_RANGE, CalibrationError, checked_pad_matrices
from physics.labels import place_points_per_frame
from physics.pads import PadModel
from physics.pseudo_labels import (
    Block,
    HeuristicParams,
    SpreadConfig,
    episode_groups,
    heuristic_probability,
    inward_normals,
    solve_and_spread,
    wrench_signal,
    zeroed_tactile_wrench,
)
from physics.socp_problem import SocpConfig
from pipeline.context import StageContext
from pipeline.errors import UserError, warn
from pipeline.runtime import iter_items
from schemas.base import config_from
from schemas.params import LabelRealParams
from schemas.real import STATUS_NAMES


class _Pending:
    """Per-frame block inputs carried across episode groups, so SOCP blocks keep their global frame ranges."""

    FIELDS = ("points", "normals", "prob", "hand_pose", "wrench", "solve", "height")

    def __init__(self) -> None:
        self.parts: list[tuple[np.ndarray, ...]] = []
        self.rows = 0

    def add(self, *arrays: np.ndarray) -> None:
        self.parts.append(arrays)
        self.rows += len(arrays[0])

    def take(self, n: int) -> Block:
        cols = [np.concatenate(c) if len(self.parts) > 1 else c[0] for c in zip(*self.parts, strict=True)]
        rest = tuple(c[n:] for c in cols)
        self.parts, self.rows = ([rest] if len(rest[0]) else []), len(rest[0])
        return Block(**{f: c[:n] for f, c in zip(self.FIELDS, cols, strict=True)})


def run(ctx: StageContext) -> None:
    p = ctx.section_as(LabelRealParams)
    m = ctx.read("measured")
    cal = ctx.read_json("calibration")
    scale = cal.get("scale")
    if not isinstance(scale, int | float) or isinstance(scale, bool) or not SCALE_RANGE[0] <= scale <= SCALE_RANGE[1]:
        raise UserError(
            f"real/calibration.json: scale: expected {SCALE_RANGE[0]} ≤ scale ≤ {SCALE_RANGE[1]}, found {scale!r}"
        )
    matrices = pad_matrices_of(cal)
    off = m.numpy("frame_offsets")
    n = int(off[-1])
    tool_points, tool_normals = m.numpy("tool_points").astype(np.float64), m.numpy("tool_normals")
    rows = {k: m.reader(k) for k in ("tool", "tool_pose", "markers", "table_z", "episode", "hand_pose")}
    heuristic = config_from(HeuristicParams, p, ctx.params.label_prob)  # eps and the gate here, the label's shape there
    model = m.attrs["sensor_model"]
    pads = [PadModel.nominal(model["k_t"], model["k_n"], float(g)) for g in m.numpy("grasp_half_gap")]
    # the section holds two epsilons (the candidate band's and the SOCP's): the one rename, docs/decisions.md #27
    config = config_from(SocpConfig, p, eps=p.socp_eps)
    lf = ctx.params.label_force
    spread = SpreadConfig(lf.lambda_dist, lf.d_thresh, lf.percentile) if p.spread else None
    step = p.frames_per_block
    w = ctx.writer("real_labels")
    out = {
        k: w.appender(k, n) for k in ("prob", "force", "in_contact", "valid", "status", "wrench_residual", "wrench_tac")
    }

    def blocks() -> Iterator[Block]:
        """Whole episodes at a time (the heuristic's noise floor and the wrench zero are per episode), cut into
        the same `step`-frame blocks as one pass over every frame would give."""
        pending = _Pending()
        for e_lo, e_hi in episode_groups(off, step):
            lo, hi = int(off[e_lo]), int(off[e_hi])
            tool, pose = rows["tool"].read(lo, hi), rows["tool_pose"].read(lo, hi)
            points = place_points_per_frame(tool_points, tool, pose)
            markers = rows["markers"].read(lo, hi).astype(np.float64)
            table_z = rows["table_z"].read(lo, hi)
            wrench = zeroed_tactile_wrench(markers, off[e_lo : e_hi + 1] - lo, pads[e_lo:e_hi], cal["scale"], matrices)
            signal = wrench_signal(wrench) if p.gate == "wrench" else None
            prob, in_contact, _ = heuristic_probability(
                points, table_z, markers, rows["episode"].read(lo, hi), heuristic, signal
            )
            out["prob"].append(prob)
            out["in_contact"].append(in_contact.astype(np.int8))
            out["wrench_tac"].append(wrench)
            pending.add(
                points,
                inward_normals(tool_normals, tool, pose),
                prob,
                rows["hand_pose"].read(lo, hi),
                wrench,
                in_contact,
                points[..., 2] - table_z[:, None],
            )
            while pending.rows >= step:
                yield pending.take(step)
        if pending.rows:
            yield pending.take(pending.rows)

    empty = np.flatnonzero(np.diff(off) == 0).tolist()
    if empty:  # legal in a recording: no frames to label, but say so
        warn(f"label-real: skipped {len(empty)} empty episode(s) of the recording: {empty[:10]}")
        ctx.note("empty_episodes", empty)
    valid = [STATUS_NAMES.index(s) for s in ("no_contact", "optimal", "optimal_inaccurate")]
    reasons: set[str] = set()
    forceless = 0
    for force, status, residual, why in iter_items(
        solve_and_spread,
        blocks(),
        label="label-real",
        total=-(-n // step),
        config=config,
        spread=spread,
        normal_only=p.normal_only,
    ):
        out["force"].append(force)
        out["status"].append(status)
        out["valid"].append(np.isin(status, valid).astype(np.int8))
        out["wrench_residual"].append(residual)
        reasons.update(r for r in why if r)
        forceless += solved_without_force(force, status)
    if forceless:  # a label of no force on a frame the gate calls contact and the SOCP solved: say so
        warn(f"label-real: {forceless} solved frame(s) in contact carry no force (every solved force pulled)")
        ctx.note("solved_frames_without_force", forceless)
    w.set_attrs(
        status_names=list(STATUS_NAMES),
        reasons=sorted(reasons),
        calibration_scale=cal["scale"],
        calibration_model="scalar" if matrices is None else "matrix",
        normal_only=p.normal_only,
        spread=p.spread,
        gate=p.gate,
    )


def solved_without_force(force: np.ndarray, status: np.ndarray) -> int:
    """Frames (force (F, P, 3), status (F,)) the SOCP solved whose label carries no force at all: where every
    solved force pulled, the normal part (`label_real.normal_only`) leaves nothing; valid, but worth a count."""
    solved = np.isin(status, [STATUS_NAMES.index(s) for s in ("optimal", "optimal_inaccurate")])
    return int((solved & ~np.abs(force).reshape(len(force), -1).any(axis=1)).sum())


def pad_matrices_of(cal: dict) -> np.ndarray | None:
    """calibration.json's per-pad matrices (2, 3, 3), checked; None, with a warning, for a scalar calibration
    (a format-1 session: weights along one axis cannot fit a matrix)."""
    if cal.get("model", "scalar") == "scalar":
        warn(
            "label-real: the calibration is one scalar (a one-axis session, calibration format 1): the SOCP's wrench "
            "keeps the sensor's per-pad and per-axis gain errors; record a format-2 session at several gripper "
            "orientations for per-pad matrices (docs/measurement-format.md)"
        )
        return None
    try:
        return checked_pad_matrices(cal)
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
