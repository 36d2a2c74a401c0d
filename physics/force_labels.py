"""Dense force labels (docs/design.md 5.5, the paper's "Dense Force Labeling by Extrapolation"): manifold forces
extrapolated to every tool point, clipped, and scaled so a frame's labels add up to its net contact force.

Force labels follow one convention wherever they are made: a frame's labels add up to the net contact
force. Here (label-force and the world oracle of measure) that is ‖Σ_i f_i‖ = ‖Σ_j F_j n_j‖
(conserve_total; paper erratum 4); the SOCP pseudo-labels of label-real meet it with the solved forces'
normal part (`label_real.normal_only`, docs/decisions.md #59; without it, the measured wrench's force,
friction included). Signed distances follow physics.labels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics.labels import EpisodeGeometry, depth_modulation, episode_sdf, place_points
from schemas.params.labels import LabelForceParams

#: the labels' defaults are the params section's (schemas/params/labels.py), stated once there
_FORCE = LabelForceParams()

# Keeps the (contacts x points) temporaries of extrapolate_forces at about 50 MB: per pair we hold
# the offset vector (3), the weight (1) and the weighted force (3) in float64, ~64 B with slack.
_MAX_PAIRS = 750_000
# clip_magnitudes sorts (frames x points) magnitudes; bound that block to ~50 MB of float64.
_MAX_CLIP_ELEMS = 6_000_000


def _check_offsets(offsets: np.ndarray, n_frames: int, n_contacts: int) -> np.ndarray:
    offsets = np.asarray(offsets, dtype=np.int64)
    if offsets.shape != (n_frames + 1,):
        raise ValueError(f"offsets must have shape ({n_frames + 1},), got {offsets.shape}")
    if offsets[0] != 0 or offsets[-1] != n_contacts or np.any(np.diff(offsets) < 0):
        raise ValueError("offsets must start at 0, be non-decreasing and end at the number of contacts")
    return offsets


def _frame_chunks(offsets: np.ndarray, n_points: int, max_pairs: int) -> list[tuple[int, int]]:
    """Consecutive frame ranges whose contacts x points stay under max_pairs (>= 1 frame each)."""
    cap = max(max_pairs // max(n_points, 1), 1)
    n_frames = len(offsets) - 1
    chunks: list[tuple[int, int]] = []
    f0 = 0
    while f0 < n_frames:
        f1 = int(np.searchsorted(offsets, offsets[f0] + cap, side="right")) - 1
        f1 = min(max(f1, f0 + 1), n_frames)  # a frame with more contacts than cap goes alone
        chunks.append((f0, f1))
        f0 = f1
    return chunks


def extrapolate_forces(
    points: np.ndarray,
    sdf: np.ndarray,
    contact_pos: np.ndarray,
    contact_force: np.ndarray,
    offsets: np.ndarray,
    lambda_dist: float = _FORCE.lambda_dist,
    d_thresh: float = _FORCE.d_thresh,
    max_pairs: int = _MAX_PAIRS,
) -> np.ndarray:
    """f_i = S(d_i) Σ_j w_ij F_j n_j / Σ_j w_ij, w_ij = 1/(1 + (λ_dist ‖x_j − p_i‖)²).

    points (F, P, 3) world, sdf (F, P), contact_pos (C, 3) world, contact_force (C, 3) = F_j n_j
    on the tool, offsets (F+1,) ragged contacts per frame. Sums run over the point's own frame's
    contacts; frames without contacts get zero force. Returns (F, P, 3) float64.
    """
    points = np.asarray(points, dtype=np.float64)
    sdf = np.asarray(sdf, dtype=np.float64)
    contact_pos = np.asarray(contact_pos, dtype=np.float64).reshape(-1, 3)
    contact_force = np.asarray(contact_force, dtype=np.float64).reshape(-1, 3)
    n_frames, n_points, _ = points.shape
    if sdf.shape != (n_frames, n_points):
        raise ValueError(f"sdf must have shape {(n_frames, n_points)}, got {sdf.shape}")
    if contact_pos.shape != contact_force.shape:
        raise ValueError("contact_pos and contact_force must both be (C, 3)")
    offsets = _check_offsets(offsets, n_frames, len(contact_pos))

    out = np.zeros((n_frames, n_points, 3), dtype=np.float64)
    lam2 = lambda_dist * lambda_dist
    for f0, f1 in _frame_chunks(offsets, n_points, max_pairs):
        c0, c1 = int(offsets[f0]), int(offsets[f1])
        if c1 == c0:
            continue
        counts = np.diff(offsets[f0 : f1 + 1])
        frame_of_contact = np.repeat(np.arange(f0, f1), counts)  # (Cc,)
        diff = points[frame_of_contact] - contact_pos[c0:c1, None, :]  # (Cc, P, 3)
        w = 1.0 / (1.0 + lam2 * np.einsum("cpk,cpk->cp", diff, diff))  # (Cc, P)
        wf = w[:, :, None] * contact_force[c0:c1, None, :]  # (Cc, P, 3)
        # Segment sums per frame: reduceat over the start of every nonempty frame; empty frames
        # have no rows, so consecutive nonempty starts bound exactly one frame's contacts.
        nonempty = counts > 0
        starts = offsets[f0:f1][nonempty] - c0
        num = np.add.reduceat(wf, starts, axis=0)  # (Fn, P, 3)
        den = np.add.reduceat(w, starts, axis=0)  # (Fn, P), > 0 since every w > 0
        frames = np.arange(f0, f1)[nonempty]
        scale = depth_modulation(sdf[frames], d_thresh) / den
        out[frames] = num * scale[:, :, None]
    return out


def clip_magnitudes(forces: np.ndarray, percentile: float = _FORCE.percentile) -> np.ndarray:
    """Per frame, scale force magnitudes above the frame's `percentile` down to it (directions kept).

    The percentile is taken over the frame's nonzero-magnitude points only: most tool points are
    beyond the 5 mm gap and carry exactly zero force, so a percentile over all points would be 0
    for a small contact patch and clipping would erase it. Frames with < 2 nonzero points are
    left unchanged (nothing to call an outlier). Matches np.percentile's default linear method.
    """
    forces = np.asarray(forces, dtype=np.float64)
    n_frames, n_points, _ = forces.shape
    out = forces.copy()
    step = max(_MAX_CLIP_ELEMS // max(n_points, 1), 1)
    q = percentile / 100.0
    for f0 in range(0, n_frames, step):
        block = out[f0 : f0 + step]
        mag = np.linalg.norm(block, axis=-1)  # (B, P)
        n = np.count_nonzero(mag > 0.0, axis=1)  # (B,)
        # Sorted ascending, a frame's n nonzero magnitudes occupy the last n slots.
        srt = np.sort(mag, axis=1)
        pos = (np.maximum(n, 1) - 1) * q  # numpy 'linear': virtual index (n-1)·q
        lo = np.floor(pos).astype(np.int64)
        hi = np.minimum(lo + 1, np.maximum(n - 1, 0))
        base = n_points - n
        v_lo = np.take_along_axis(srt, np.clip(base + lo, 0, n_points - 1)[:, None], axis=1)[:, 0]
        v_hi = np.take_along_axis(srt, np.clip(base + hi, 0, n_points - 1)[:, None], axis=1)[:, 0]
        t = pos - lo
        # numpy's _lerp, including its switch to the upper end for t >= 0.5, so caps match
        # np.percentile bit for bit.
        cap = np.where(t >= 0.5, v_hi - (v_hi - v_lo) * (1.0 - t), v_lo + (v_hi - v_lo) * t)  # (B,)
        cap = np.where(n >= 2, cap, np.inf)
        over = mag > cap[:, None]
        factor = np.ones_like(mag)
        np.divide(np.broadcast_to(cap[:, None], mag.shape), mag, out=factor, where=over)
        block *= factor[:, :, None]
    return out


def frame_totals(forces: np.ndarray, contact_force: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(manifold total (F,), label total (F,)): ‖Σ_j F_j n_j‖ over a frame's contacts, ‖Σ_i f_i‖ over its points.

    "Total" is the norm of the vector sum, the net force a wrench sensor reads (the SOCP of physics.socp
    explains exactly that: its Σ_i f_i is the measured wrench's force part; the pseudo-labels keep its normal
    part, docs/decisions.md #59). forces (F, P, 3),
    contact_force (C, 3) = F_j n_j, offsets (F+1,) ragged contacts per frame; a frame without
    contacts has manifold total 0.
    """
    forces = np.asarray(forces, dtype=np.float64)
    contact_force = np.asarray(contact_force, dtype=np.float64).reshape(-1, 3)
    n_frames = forces.shape[0]
    offsets = _check_offsets(offsets, n_frames, len(contact_force))
    manifold = np.zeros((n_frames, 3))
    np.add.at(manifold, np.repeat(np.arange(n_frames), np.diff(offsets)), contact_force)
    return np.linalg.norm(manifold, axis=1), np.linalg.norm(forces.sum(axis=1), axis=1)


def conserve_total(forces: np.ndarray, contact_force: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Each frame's labels times one positive scalar, so that ‖Σ_i f_i‖ = ‖Σ_j F_j n_j‖ (frame_totals).

    The paper's extrapolation is not force-conserving: every point within the gap gets S(d_i) times a
    weighted *average* of the contact forces (with one contact, f_i = S(d_i) F n), so a frame's labels
    add up to about Σ_i S(d_i) times the manifold's force (median 4.05x on the default run,
    docs/paper-errata.md §4). The SOCP pseudo-labels of real frames are scaled by the wrench they
    explain, and the model is trained on both; so the sim labels (and the world oracle, made by the same
    function) carry the manifold's net normal force, and the pseudo-labels the normal part of the solved
    forces (docs/decisions.md #59: the SOCP's own total also holds the friction the normal-only manifold
    forces leave out, on a flat table up to sqrt(1 + μ²) more, 1.118 when sliding at μ = 0.5).

    One scalar per frame keeps the paper's spatial profile (every ratio between two points of a frame,
    directions included) and commutes with the percentile clipping (the cap scales with it). Frames
    with no contact stay zero; a frame whose labels sum to zero (no point within the gap) cannot be
    scaled and stays zero, so its label total reads 0 against the manifold's.
    """
    forces = np.asarray(forces, dtype=np.float64)
    manifold, label = frame_totals(forces, contact_force, offsets)
    scale = np.divide(manifold, label, out=np.zeros_like(manifold), where=label > 0)
    return forces * scale[:, None, None]


def label_forces(
    points: np.ndarray,
    sdf: np.ndarray,
    contact_pos: np.ndarray,
    contact_force: np.ndarray,
    offsets: np.ndarray,
    lambda_dist: float = _FORCE.lambda_dist,
    d_thresh: float = _FORCE.d_thresh,
    percentile: float = _FORCE.percentile,
) -> np.ndarray:
    """Dense force labels (F, P, 3): kernel extrapolation, per-frame outlier clipping, then each frame
    scaled so its labels' net force has the manifold's magnitude (conserve_total: the one force-label
    convention the sim labels, the world oracle and the SOCP pseudo-labels share)."""
    forces = extrapolate_forces(points, sdf, contact_pos, contact_force, offsets, lambda_dist, d_thresh)
    return conserve_total(clip_magnitudes(forces, percentile), contact_force, offsets)


# ---------------------------------------------------------------------------------------- per episode
@dataclass(frozen=True)
class EpisodeContacts:
    """The episode's contact manifolds, ragged per frame: world positions, normals onto the tool, forces."""

    offsets: np.ndarray  # (F + 1,)
    pos_world: np.ndarray  # (C, 3)
    normal: np.ndarray  # (C, 3)
    normal_force: np.ndarray  # (C,)

    def frame_loads(self) -> np.ndarray:
        """(F,) each frame's summed contact normal force (N): the load the environment carries."""
        frames = len(self.offsets) - 1
        owner = np.repeat(np.arange(frames), np.diff(self.offsets))
        return np.bincount(owner, weights=self.normal_force, minlength=frames)


#: the load (N) the environment must carry for a frame to count as touching: the world oracle's gate, and the sim
#: labels' where `label_prob.touch_gate` is on (docs/decisions.md #54, #61). The truth of touch, well below what a
#: GelSight Mini resolves (~0.05 N), not the sensor's verdict
TOUCH_LOAD = 0.01


def touch_gated(prob: np.ndarray, contacts: EpisodeContacts) -> np.ndarray:
    """Contact probabilities (F, P) kept in the frames where the environment carries more than TOUCH_LOAD of the
    tool, zero in the others: contact means touch, as the paper's real labels define it (their tactile gate)."""
    return prob * (contacts.frame_loads() > TOUCH_LOAD)[:, None]


def episode_forces(
    geo: EpisodeGeometry,
    contacts: EpisodeContacts,
    lambda_dist: float = _FORCE.lambda_dist,
    d_thresh: float = _FORCE.d_thresh,
    percentile: float = _FORCE.percentile,
    frames_per_call: int = _FORCE.frames_per_call,
    sdf: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(force (F, P, 3), manifold total ‖Σ_j F_j n_j‖ (F,), label total ‖Σ_i f_i‖ (F,)) of one episode.

    label_forces makes the labels force-conserving (conserve_total), so the two totals are equal in
    every frame with a point within the gap; they are returned (and stored) so the invariant stays
    inspectable on the artifact. sdf (F, P): the signed distances of these points at these poses when
    already known (the label-prob stage stores them: the same Open3D call on the same float32 points, so
    the same values); None computes them here (episode_sdf).
    """
    n_frames, n_points = len(geo.poses), len(geo.points_tool)
    if sdf is not None and np.shape(sdf) != (n_frames, n_points):
        raise ValueError(f"sdf must have shape {(n_frames, n_points)}, got {np.shape(sdf)}")
    offsets = _check_offsets(contacts.offsets, n_frames, len(contacts.normal_force))
    counts = np.diff(offsets)
    # A frame without contacts has zero labels and zero totals whatever its points do, and every step below is
    # per frame, so only the frames with contacts are placed, labelled and clipped (same values, bit for bit).
    hit = np.flatnonzero(counts > 0)
    forces = np.zeros((n_frames, n_points, 3))
    manifold_total, label_total = np.zeros(n_frames), np.zeros(n_frames)
    if len(hit) == 0:
        return forces, manifold_total, label_total
    poses = geo.poses[hit]
    if sdf is None:
        sdf_hit = episode_sdf(EpisodeGeometry(geo.points_tool, poses, geo.environment), frames_per_call)
    else:
        sdf_hit = np.asarray(sdf, dtype=np.float64)[hit]
    sub_offsets = np.concatenate([[0], np.cumsum(counts[hit])])
    points = place_points(geo.points_tool, poses)
    contact_force = contacts.normal * contacts.normal_force[:, None]
    f = label_forces(
        points,
        sdf_hit,
        contacts.pos_world,
        contact_force,
        sub_offsets,
        lambda_dist=lambda_dist,
        d_thresh=d_thresh,
        percentile=percentile,
    )
    forces[hit] = f
    manifold_total[hit], label_total[hit] = frame_totals(f, contact_force, sub_offsets)
    return forces, manifold_total, label_total
