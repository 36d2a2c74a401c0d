"""label_force: frames/s of physics.force_labels.episode_forces on a simulated scraper episode with contacts.

Ours: the stage's per-episode call, episode_forces(EpisodeGeometry, EpisodeContacts, sdf=...) with the
stage's defaults (lambda_dist 50, d_thresh -5 mm, percentile 98) and the signed distances as the stage reads
them from label_prob.zarr (float32 there, widened): placing, kernel extrapolation, per-frame clipping, force
conservation, the two totals. Raw: the bare extrapolation core in numpy on the same already-placed points,
the same SDF and the same contacts, one shot with no chunking or checks: w_ij = 1/(1 + (lambda |x_j - p_i|)^2),
per-frame segment sums by np.add.reduceat, depth modulation. Both in CPU seconds; target ours/raw >= 0.4.
A second line, label_force[recompute sdf], is the path before label-force read the stored SDF (docs/decisions.md
#13: episode_forces computing
the SDF itself, as the measure stage's world oracle still does; its CPU seconds include Open3D's threads); the
JSON splits ours into SDF / extrapolation / clipping.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench._common import compare, measure, record, row, spec, tool

CATEGORY = "scraper"


def run() -> dict[str, Any]:
    from physics.force_labels import EpisodeContacts, clip_magnitudes, episode_forces, extrapolate_forces
    from physics.labels import EpisodeGeometry, episode_sdf, place_points

    rec, t, s = record(CATEGORY), tool(CATEGORY), spec(CATEGORY)
    geo = EpisodeGeometry(t.points.astype(np.float64), rec.tool_pose, s.environment.to_vector())
    contacts = EpisodeContacts(
        offsets=rec.contact_offsets,
        pos_world=rec.contact_pos_world,
        normal=rec.contact_normal,
        normal_force=rec.contact_normal_force,
    )
    frames = rec.n_frames
    lam, d_thresh = 50.0, -0.005

    # the raw core's inputs, prepared outside its timed region
    points = place_points(geo.points_tool, geo.poses)
    sdf = episode_sdf(geo)
    stored_sdf = sdf.astype(np.float32).astype(np.float64)  # what the stage reads back from label_prob.zarr
    assert np.array_equal(stored_sdf, sdf), "episode_sdf's values are float32 (Open3D): the store keeps them exactly"
    cforce = contacts.normal * contacts.normal_force[:, None]
    counts = np.diff(contacts.offsets)
    frame_of = np.repeat(np.arange(frames), counts)
    nonempty = counts > 0
    starts = contacts.offsets[:-1][nonempty]
    hit = np.flatnonzero(nonempty)
    mod = np.sqrt(np.maximum(1.0 + sdf[hit] / d_thresh, 0.0))  # S(d), d = -s

    def raw() -> np.ndarray:
        diff = points[frame_of] - contacts.pos_world[:, None, :]
        w = 1.0 / (1.0 + lam * lam * np.einsum("cpk,cpk->cp", diff, diff))
        num = np.add.reduceat(w[:, :, None] * cforce[:, None, :], starts, axis=0)
        den = np.add.reduceat(w, starts, axis=0)
        out = np.zeros(points.shape)
        out[hit] = num * (mod / den)[:, :, None]
        return out

    ref = extrapolate_forces(points, sdf, contacts.pos_world, cforce, contacts.offsets, lam, d_thresh)
    if not np.allclose(raw(), ref, rtol=1e-10, atol=1e-12):
        raise AssertionError("bench label_force: the raw core disagrees with extrapolate_forces")

    t_ours, t_raw = compare(lambda: episode_forces(geo, contacts, sdf=stored_sdf), raw)
    t_full, t_raw_full = compare(lambda: episode_forces(geo, contacts), raw)
    t_extra = measure(
        lambda: extrapolate_forces(points, sdf, contacts.pos_world, cforce, contacts.offsets, lam, d_thresh)
    )
    t_sdf = measure(lambda: episode_sdf(geo))
    t_clip = measure(lambda: clip_magnitudes(ref, 98.0))
    return {
        # CPU seconds of this process (both sides are single-threaded numpy; a busy neighbour on the shared
        # cores inflates wall time at random), wall ratios in the JSON
        "rows": [
            row("label_force", "frames/cpu-s", frames / t_ours.cpu, frames / t_raw.cpu, target=0.4),
            row("label_force[recompute sdf]", "frames/cpu-s", frames / t_full.cpu, frames / t_raw_full.cpu),
        ],
        "wall_ratio": t_raw.wall / t_ours.wall,
        "wall_ratio_recompute_sdf": t_raw_full.wall / t_full.wall,
        "episode": {
            "category": CATEGORY,
            "frames": frames,
            "frames_with_contacts": int(nonempty.sum()),
            "contacts": int(len(contacts.normal_force)),
            "points_per_frame": int(len(geo.points_tool)),
        },
        "breakdown_frames_per_s": {
            "episode_forces(sdf=stored)": frames / t_ours.wall,
            "episode_forces(sdf recomputed)": frames / t_full.wall,
            "episode_sdf": frames / t_sdf.wall,
            "extrapolate_forces": frames / t_extra.wall,
            "clip_magnitudes": frames / t_clip.wall,
            "raw_core": frames / t_raw.wall,
        },
        "ratio_extrapolate_forces_vs_raw_core": t_raw.wall / t_extra.wall,
        "timing": {
            "episode_forces": t_ours.as_dict(),
            "episode_forces_recompute_sdf": t_full.as_dict(),
            "raw_core": t_raw.as_dict(),
            "extrapolate_forces": t_extra.as_dict(),
            "episode_sdf": t_sdf.as_dict(),
            "clip_magnitudes": t_clip.as_dict(),
        },
        "note": "ratio = ours / raw frames per second; ours includes placing, clipping and conservation, which the "
        "raw core does not do; the [recompute sdf] line also includes the Open3D SDF",
    }
