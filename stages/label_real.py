"""Stage `label-real`: pseudo ground truth for the measured frames (heuristic probability + SOCP forces)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics.labels import place_points_per_frame
from physics.pads import PadModel
from physics.pseudo_labels import HeuristicParams, heuristic_probability, inward_normals, zeroed_tactile_wrench
from physics.socp import SocpConfig, SocpSolver
from pipeline.context import StageContext
from pipeline.runtime import map_items
from schemas.real import STATUS_NAMES


@dataclass(frozen=True)
class Block:
    """A run of frames to solve: world points and inward normals of the candidates, poses, wrenches."""

    points: np.ndarray  # (F, P, 3)
    normals: np.ndarray  # (F, P, 3) inward
    prob: np.ndarray  # (F, P)
    hand_pose: np.ndarray  # (F, 7)
    wrench: np.ndarray  # (F, 6)
    solve: np.ndarray  # (F,) bool: frames in contact


def solve_block(block: Block, config: SocpConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """(forces, status index, residual, reasons) of one block; frames out of contact get zero force."""
    n = len(block.prob)
    forces = np.zeros(block.points.shape)
    status = np.zeros(n, dtype=np.int8)  # no_contact
    residual = np.zeros(n)
    reasons = [""] * n
    idx = np.flatnonzero(block.solve)
    if idx.size:
        sol = SocpSolver(config).solve_frames(block.points[idx], block.normals[idx], block.prob[idx],
                                              block.hand_pose[idx], block.wrench[idx])
        forces[idx] = sol.forces
        residual[idx] = sol.residual_norm
        for j, i in enumerate(idx):
            s = str(sol.status[j])
            status[i] = STATUS_NAMES.index(s) if sol.valid[j] and s in STATUS_NAMES else (
                STATUS_NAMES.index("no_candidates") if s == "no_candidates" else STATUS_NAMES.index("invalid"))
            reasons[i] = str(sol.reason[j])
    return forces, status, residual, reasons


def run(ctx: StageContext) -> None:
    p = ctx.section
    m = ctx.read("measured")
    cal = ctx.read_json("calibration")
    tool, pose = m.numpy("tool"), m.numpy("tool_pose")
    points = place_points_per_frame(m.numpy("tool_points").astype(np.float64), tool, pose)
    normals = inward_normals(m.numpy("tool_normals"), tool, pose)
    markers = m.numpy("markers").astype(np.float64)
    prob, in_contact, _ = heuristic_probability(
        points, m.numpy("table_z"), markers, m.numpy("episode"),
        HeuristicParams(eps=p.eps, k_shape=ctx.params.label_prob.k, half_gap=ctx.params.label_prob.half_gap,
                        noise_frames=p.noise_frames, noise_k=p.noise_k),
    )
    model = m.attrs["sensor_model"]
    pads = [PadModel.nominal(model["k_t"], model["k_n"], float(g)) for g in m.numpy("grasp_half_gap")]
    wrench = zeroed_tactile_wrench(markers, m.numpy("frame_offsets"), pads, cal["scale"])
    config = SocpConfig(lam=p.lam, eps=p.socp_eps, cone_ratio=p.cone_ratio, max_points=p.max_points)
    step = p.frames_per_block
    blocks = [
        Block(points[i : i + step], normals[i : i + step], prob[i : i + step], m.numpy("hand_pose")[i : i + step],
              wrench[i : i + step], in_contact[i : i + step])
        for i in range(0, len(tool), step)
    ]
    results = map_items(solve_block, blocks, label="label-real", config=config)
    status = np.concatenate([r[1] for r in results])
    w = ctx.writer("real_labels")
    w.write("prob", prob)
    w.write("force", np.concatenate([r[0] for r in results]))
    w.write("in_contact", in_contact.astype(np.int8))
    w.write("valid", np.isin(status, [STATUS_NAMES.index(s) for s in ("no_contact", "optimal", "optimal_inaccurate")]).astype(np.int8))
    w.write("status", status)
    w.write("wrench_residual", np.concatenate([r[2] for r in results]))
    w.write("wrench_tac", wrench)
    reasons = sorted({r for res in results for r in res[3] if r})
    w.set_attrs(status_names=list(STATUS_NAMES), reasons=reasons, calibration_scale=cal["scale"])

