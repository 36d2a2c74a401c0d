"""Pseudo ground truth of real frames: the heuristic contact probability (docs/design.md 5.7, paper "Heuristic Contact
Probability") below, and the SOCP forces by block of frames (`solve_block`, the label-real stage's per-block work).

1. Candidates: tool points with p_z < z_table + ε (world frame; a flat table of known height).
2. Gate: a frame is in contact only if its contact signal — the paper's: the mean over all 2 x 63 markers of
   ‖m_f − m_first‖ (the full (u_x, u_y, e) vector, relative to the episode's first frame); or, with
   `label_real.gate: wrench`, the magnitude of the calibrated wrench's net force relative to the first frame
   (`wrench_signal`) — exceeds the episode's noise threshold  mean + k·std  of that signal over the episode's
   pre-contact frames 1..N (frame 0 is the reference itself, identically 0, so it is left out). For Gaussian noise and
   large N the gate's false-positive rate is 1 − Φ(k) (k = 3: 0.13 %); with N samples the exact rate
   is P(t_{N−1} > k / sqrt(1 + 1/N)), a little higher. An episode with fewer than 2 pre-contact frames
   gets an infinite threshold: no frame of it is called in contact rather than a guess.
3. Soft labels on candidates of in-contact frames, the sim label's form on the height above the table,
   h = p_z − z_table, standing in for the signed distance (physics.labels.contact_probability):
       c = exp(−(max(h, 0)/λ)^k),  λ = half_gap / (ln 2)^{1/k}   (k = 1.7, half_gap = 5 mm),
   so a real point and a sim point at the same gap get the same label (1 on or below the table,
   0.5 at 5 mm). Points at or above z_table + ε and frames out of contact get 0; with ε = half_gap
   the cut falls where sim labels cross 0.5, the contact decision threshold.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from physics.calibration import calibrated_wrench
from physics.force_labels import label_forces
from physics.labels import contact_probability
from physics.pads import PadModel
from physics.rotations import quat_to_matrix
from physics.socp import SocpInputs, SocpSolver
from physics.socp_problem import SocpConfig
from schemas.params.labels import LabelProbParams
from schemas.params.real import LabelRealParams
from schemas.real import STATUS_NAMES

_PROB, _REAL = LabelProbParams(), LabelRealParams()


@dataclass(frozen=True)
class HeuristicParams:
    """eps: candidate band above the table (m); k, half_gap: the sim label's shape and its p = 0.5 gap (the
    label_prob section's); noise_frames N: pre-contact frames (after the first) that set the threshold;
    noise_k: k in mean + k·std. Defaults: the params sections' (schemas/params/), stated once there."""

    eps: float = _REAL.eps
    k: float = _PROB.k
    half_gap: float = _PROB.half_gap
    noise_frames: int = _REAL.noise_frames
    noise_k: float = _REAL.noise_k


def candidate_mask(points_world: np.ndarray, table_z: np.ndarray | float, eps: float = _REAL.eps) -> np.ndarray:
    """(F, P) bool: p_z < z_table + eps; table_z scalar or (F,)."""
    z = np.asarray(points_world, dtype=np.float64)[..., 2]
    table = np.broadcast_to(np.asarray(table_z, dtype=np.float64), z.shape[:1])
    return z < table[:, None] + eps


def _episode_rank(episode: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(unique ids (E,), episode index per frame (F,), position of each frame within its episode (F,)).

    Frames are taken in their given order within an episode (they need not be contiguous)."""
    ids, inv = np.unique(np.asarray(episode), return_inverse=True)
    order = np.argsort(inv, kind="stable")
    counts = np.bincount(inv, minlength=len(ids))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.empty(len(inv), dtype=np.int64)
    rank[order] = np.arange(len(inv)) - np.repeat(starts, counts)
    return ids, inv, rank


def contact_signal(markers: np.ndarray, episode: np.ndarray) -> np.ndarray:
    """(F,) mean marker displacement magnitude relative to each episode's first frame; markers (F, 2, 63, 3)."""
    m = np.asarray(markers, dtype=np.float64)
    ids, inv, rank = _episode_rank(episode)
    first = np.empty(len(ids), dtype=np.int64)
    first[inv[rank == 0]] = np.flatnonzero(rank == 0)
    d = m - m[first[inv]]
    return np.linalg.norm(d, axis=-1).reshape(len(m), -1).mean(axis=1)


def wrench_signal(wrench: np.ndarray) -> np.ndarray:
    """(F,) the net force magnitude of zeroed grasp wrenches (F, 6) (`zeroed_tactile_wrench`), the other gate's signal.

    Only a net load is evidence that something outside the hand pushes the tool: a marker pattern that carries
    none (gel creep, a dilation, a pad's gain drift at rest) moves every marker's magnitude, but its loads cancel in
    the sum over the pads, and the markers' independent noise averages down in it instead of rectifying
    (docs/decisions.md #64). A norm: the same in the gripper's frame as in the world's."""
    return np.linalg.norm(np.asarray(wrench, dtype=np.float64)[:, :3], axis=1)


def noise_thresholds(
    signal: np.ndarray, episode: np.ndarray, noise_frames: int = 10, noise_k: float = 3.0
) -> tuple[np.ndarray, np.ndarray]:
    """(unique episode ids (E,), threshold (E,)): mean + k·std (ddof 1) of the signal over frames 1..N."""
    s = np.asarray(signal, dtype=np.float64)
    ids, inv, rank = _episode_rank(episode)
    pre = (rank >= 1) & (rank <= noise_frames)
    n = np.bincount(inv[pre], minlength=len(ids)).astype(np.float64)
    # float always: bincount of no weights at all (one-frame episodes) comes back int64
    total = np.bincount(inv[pre], weights=s[pre], minlength=len(ids)).astype(np.float64)
    mean = np.divide(total, n, out=np.zeros_like(total), where=n > 0)
    sq = np.bincount(inv[pre], weights=(s[pre] - mean[inv[pre]]) ** 2, minlength=len(ids)).astype(np.float64)
    std = np.sqrt(np.divide(sq, n - 1.0, out=np.zeros_like(sq), where=n > 1))
    return ids, np.where(n >= 2, mean + noise_k * std, np.inf)


def heuristic_probability(
    points_world: np.ndarray,
    table_z: np.ndarray | float,
    markers: np.ndarray,
    episode: np.ndarray,
    params: HeuristicParams | None = None,
    signal: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(prob (F, P), in_contact (F,), threshold (E,) aligned with np.unique(episode)).

    points_world (F, P, 3), table_z scalar or (F,), markers (F, 2, 63, 3), episode (F,) ids; signal (F,): the
    gate's, by default the paper's mean marker displacement (`contact_signal`), else e.g. `wrench_signal`.
    """
    p = params or HeuristicParams()
    pts = np.asarray(points_world, dtype=np.float64)
    signal = contact_signal(markers, episode) if signal is None else np.asarray(signal, dtype=np.float64)
    _, thresholds = noise_thresholds(signal, episode, p.noise_frames, p.noise_k)
    _, inv, _ = _episode_rank(episode)
    in_contact = signal > thresholds[inv]
    table = np.broadcast_to(np.asarray(table_z, dtype=np.float64), pts.shape[:1])
    height = pts[..., 2] - table[:, None]
    label = contact_probability(height, k=p.k, half_gap=p.half_gap)
    keep = candidate_mask(pts, table, p.eps) & in_contact[:, None]
    return np.where(keep, label, 0.0), in_contact, thresholds


def inward_normals(normals_tool: np.ndarray, tool: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Each frame's tool normals turned into the world and flipped inward (the direction a push acts), (T, P, 3)."""
    rot = quat_to_matrix(np.asarray(poses)[:, 3:])
    return -np.matmul(np.asarray(normals_tool, dtype=np.float64)[tool], rot.transpose(0, 2, 1))


def zeroed_tactile_wrench(
    markers: np.ndarray,
    frame_offsets: np.ndarray,
    pads: list[PadModel],
    scale: float,
    pad_matrices: np.ndarray | None = None,
) -> np.ndarray:
    """The rig's calibrated wrench (T, 6), each episode zeroed on its first frame (the tool in the air).

    Zeroing removes the tool's unknown weight and the grip preload; the calibration is the calibrate stage's:
    each pad's matrix when the session fitted them, else the scalar (physics.calibration.calibrated_wrench).
    """
    wrench = np.zeros((len(markers), 6))
    for e, pad in enumerate(pads):  # one inverse model per episode: the gripper opening differs
        lo, hi = int(frame_offsets[e]), int(frame_offsets[e + 1])
        if hi > lo:
            w = calibrated_wrench(np.asarray(markers[lo:hi], dtype=np.float64), pad, pad_matrices, scale)
            wrench[lo:hi] = w - w[0]
    return wrench


# ---------------------------------------------------------------------------------------- SOCP forces by block
#: a solved frame whose wrench residual exceeds this fraction of |W| is flagged invalid; the default world's
#: worst solved frame leaves 0.068 of |W| (99th percentile 0.044)
MAX_RELATIVE_RESIDUAL = 0.5


@dataclass(frozen=True)
class Block:
    """A run of frames to solve: world points and inward normals of the candidates, poses, wrenches."""

    points: np.ndarray  # (F, P, 3)
    normals: np.ndarray  # (F, P, 3) inward
    prob: np.ndarray  # (F, P)
    hand_pose: np.ndarray  # (F, 7)
    wrench: np.ndarray  # (F, 6)
    solve: np.ndarray  # (F,) bool: frames in contact
    height: np.ndarray | None = None  # (F, P) above the measured table: where the forces are spread


@dataclass(frozen=True)
class SpreadConfig:
    """The sim labels' extrapolation (physics.force_labels.label_forces): kernel λ_dist (1/m), the gap d_thresh
    (m, negative) and the clipping percentile."""

    lambda_dist: float
    d_thresh: float
    percentile: float


def spread_forces(points: np.ndarray, height: np.ndarray, forces: np.ndarray, cfg: SpreadConfig) -> np.ndarray:
    """SOCP point forces (F, P, 3) carried to every tool point as the sim labels carry the contact manifold's:
    the given forces (the solved ones, or their normal part) are the frame's contacts, each point gets the
    depth-modulated kernel average of them (the height above the measured table as its signed distance), clipped,
    and the frame scaled back to their net force (physics.force_labels.label_forces). One force-label convention for
    sim and real: the SOCP alone puts a frame's load on the few candidates its weights favour, a profile no sim
    label has; like a sim label, a spread point's force is its neighbours' average, so it need not lie in that
    point's own friction cone (projecting onto each cone moved the labels away from the truth: docs/decisions.md
    #50)."""
    hit = np.linalg.norm(forces, axis=-1) > 0
    offsets = np.concatenate([[0], np.cumsum(hit.sum(axis=1))])
    fr, pi = np.nonzero(hit)
    return label_forces(
        points, height, points[fr, pi], forces[fr, pi], offsets, cfg.lambda_dist, cfg.d_thresh, cfg.percentile
    )


def normal_part(forces: np.ndarray) -> np.ndarray:
    """(..., 3) the forces' component along the measured table's normal (world +z), never pulling: the part of a
    solved contact force that the sim labels and the world oracle carry. Those are the contact manifold's normal
    forces (physics.force_labels); the SOCP's friction explains the wrench's shear and torque but is no part of
    the label convention, and scored against a normal-only truth it is error (docs/decisions.md #59)."""
    out = np.zeros_like(forces)
    out[..., 2] = np.maximum(forces[..., 2], 0.0)
    return out


def solve_and_spread(
    block: Block, config: SocpConfig, spread: SpreadConfig | None = None, normal_only: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """solve_block; the solved forces' normal part (`normal_only`, the sim labels' convention); then (with `spread`
    and the block's heights) the forces spread as the sim labels are. The residual stays the SOCP's own."""
    forces, status, residual, reasons = solve_block(block, config)
    if normal_only:
        forces = normal_part(forces)
    if spread is not None and block.height is not None:
        forces = spread_forces(block.points, block.height, forces, spread)
    return forces, status, residual, reasons


def solve_block(block: Block, config: SocpConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """(forces, status index, residual, reasons) of one block; frames out of contact get zero force."""
    n = len(block.prob)
    forces = np.zeros(block.points.shape)
    status = np.zeros(n, dtype=np.int8)  # no_contact
    residual = np.zeros(n)
    reasons = [""] * n
    idx = np.flatnonzero(block.solve)
    if idx.size:
        sol = SocpSolver(config).solve_frames(
            SocpInputs(block.points[idx], block.normals[idx], block.prob[idx], block.hand_pose[idx], block.wrench[idx])
        )
        forces[idx] = sol.forces
        residual[idx] = sol.residual_norm
        w_norm = np.linalg.norm(block.wrench[idx], axis=1)
        for j, i in enumerate(idx):
            s = str(sol.status[j])
            status[i] = (
                STATUS_NAMES.index(s)
                if sol.valid[j] and s in STATUS_NAMES
                else (STATUS_NAMES.index("no_candidates") if s == "no_candidates" else STATUS_NAMES.index("invalid"))
            )
            reasons[i] = str(sol.reason[j])
            if sol.valid[j] and sol.residual_norm[j] > MAX_RELATIVE_RESIDUAL * w_norm[j]:
                # solved, but the forces leave most of the measured wrench unexplained: not a label to train on
                status[i] = STATUS_NAMES.index("invalid")
                reasons[i] = (
                    f"implausible wrench residual: |G f - W| > {MAX_RELATIVE_RESIDUAL:g} |W| "
                    "(the candidates cannot explain the measured wrench)"
                )
    return forces, status, residual, reasons


def episode_groups(frame_offsets: np.ndarray, rows: int) -> Iterator[tuple[int, int]]:
    """(first, end) episode ranges of consecutive whole episodes, each of at least `rows` frames but the last."""
    start, lo = 0, int(frame_offsets[0]) if len(frame_offsets) else 0
    for e in range(len(frame_offsets) - 1):
        if int(frame_offsets[e + 1]) - lo >= rows:
            yield start, e + 1
            start, lo = e + 1, int(frame_offsets[e + 1])
    if start < len(frame_offsets) - 1:
        yield start, len(frame_offsets) - 1
