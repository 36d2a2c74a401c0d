"""The recorded geometry: does the tool touch the table where the recording puts it, and is its scan whole?

Replay and diagnose read the markers; the contact model also reads the tool's points in its recorded pose
beside the recorded table. Two rig errors are invisible to the markers and visible in the geometry:
- a tool pose or table height that is off: in contact frames the recorded tool's lowest point should sit
  on the recorded table (the simulator's does, up to its contact model); its spread over episodes beyond
  the simulator's is the vertical error the contact model must tolerate;
- a scan from one camera: a closed surface's outward normals cancel (mean resultant length ~0), a one-sided
  view's do not.
The remedies are the sizes of `train.geometry` (docs/robustness.md) that make sim training see the same;
`drift_findings` sizes them from the replay's fitted in-hand drift of the recorded pose.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from physics.rotations import quat_to_matrix

#: a scan whose normals' mean resultant length exceeds the simulator's largest by this much is one-sided
ONE_SIDED_MARGIN = 0.1
#: excess spread (m) of the contact gap below which the geometry is taken as the simulator's
GAP_TOLERANCE = 5e-4


def contact_gaps(
    points: np.ndarray,
    frame_tool: np.ndarray,
    tool_pose: np.ndarray,
    table_z: np.ndarray,
    phase: np.ndarray,
    offsets: np.ndarray,
) -> np.ndarray:
    """Per episode with contact frames: the median over its contact frames (phase 1) of the height of the
    recorded tool's lowest point above the recorded table (m). points: (tools, N, 3) tool frame;
    frame_tool, table_z, phase: per frame; tool_pose: (F, 7) world."""
    out = []
    for lo, hi in zip(offsets[:-1], offsets[1:], strict=True):
        c = np.flatnonzero(phase[lo:hi] == 1) + lo
        if len(c) == 0:
            continue
        z = (
            np.einsum("fj,fnj->fn", quat_to_matrix(tool_pose[c, 3:])[:, 2], points[frame_tool[c]])
            + tool_pose[c, None, 2]
        )
        out.append(float(np.median(z.min(axis=1) - table_z[c])))
    return np.array(out)


def robust_spread(x: np.ndarray) -> float:
    """1.4826 x the median absolute deviation: the standard deviation of the bulk, blind to the episodes
    whose contact is not with the table (a fixture, an edge)."""
    return float(1.4826 * np.median(np.abs(x - np.median(x)))) if len(x) else 0.0


def one_sidedness(normals: np.ndarray) -> np.ndarray:
    """(tools,) mean resultant length of each scan's unit normals: ~0 for a whole closed surface."""
    return np.linalg.norm(normals.mean(axis=1), axis=-1)


def compare_geometry(
    sim_gaps: np.ndarray, measured_gaps: np.ndarray, sim_normals: np.ndarray, measured_normals: np.ndarray
) -> dict[str, Any]:
    """The `geometry` block of diagnose.json: the contact gap's spread (sim, measured, excess) and the share
    of one-sided scans, with `train.geometry.table` / `one_sided` remedies where they exceed the simulator's."""
    s_sim, s_meas = robust_spread(sim_gaps), robust_spread(measured_gaps)
    excess = float(np.sqrt(max(s_meas**2 - s_sim**2, 0.0)))
    r_sim, r_meas = one_sidedness(sim_normals), one_sidedness(measured_normals)
    limit = float(r_sim.max() + ONE_SIDED_MARGIN) if len(r_sim) else ONE_SIDED_MARGIN
    share = float(np.mean(r_meas > limit)) if len(r_meas) else 0.0
    remedy: dict[str, float] = {}
    if excess > GAP_TOLERANCE:
        remedy["train.geometry.table"] = round(excess, 6)
    if share > 0:
        remedy["train.geometry.one_sided"] = round(share, 3)
    return {
        "contact_gap": {
            "sim_median": float(np.median(sim_gaps)) if len(sim_gaps) else 0.0,
            "sim_spread": s_sim,
            "measured_median": float(np.median(measured_gaps)) if len(measured_gaps) else 0.0,
            "measured_spread": s_meas,
            "excess_spread": excess,
            "episodes": int(len(measured_gaps)),
        },
        "scan": {
            "sim_resultant_max": float(r_sim.max()) if len(r_sim) else 0.0,
            "measured_resultant": [float(v) for v in r_meas],
            "one_sided_share": share,
        },
        "remedy": remedy,
    }


def drift_findings(t: np.ndarray, offsets: np.ndarray, rate: np.ndarray, rest_frames: int) -> dict[str, Any]:
    """The `in_hand_drift` block of diagnose.json from the replay's fitted drift rates (one row per non-empty
    episode): the median rates, the RMS per axis over episodes and frames of the error rate x (t - t_rest)
    they accumulate, and `train.geometry` rotation / translation remedies of that size."""
    taus = [
        t[lo:hi] - t[lo : min(hi, lo + rest_frames)].mean()
        for lo, hi in zip(offsets[:-1], offsets[1:], strict=True)
        if hi > lo
    ]
    err = np.sqrt(
        np.mean(np.concatenate([(tau[:, None] * k[None]) ** 2 for tau, k in zip(taus, rate, strict=True)]), axis=0)
    )
    rot_deg, trans = float(np.degrees(err[3:]).mean()), float(err[:3].mean())
    return {
        "fitted": True,
        "episodes": int(len(rate)),
        "rate_median": {
            "translation_mm_s": float(np.median(np.linalg.norm(rate[:, :3], axis=1)) * 1e3),
            "rotation_deg_s": float(np.degrees(np.median(np.linalg.norm(rate[:, 3:], axis=1)))),
        },
        "pose_error_rms": {"translation_mm": trans * 1e3, "rotation_deg": rot_deg},
        "remedy": {"train.geometry.rotation_deg": round(rot_deg, 3), "train.geometry.translation": round(trans, 6)},
    }
