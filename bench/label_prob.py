"""label_prob: points/s of physics.labels.episode_probabilities against Open3D's bare signed distance.

Input: 3000 frames x 256 tool points (the label-prob stage's per-episode call at a realistic size): the
default scraper's (table only) and peeler's (table + carrot union) surface points at the poses of their
simulated default episode, tiled to 3000 frames. Ours: episode_probabilities(EpisodeGeometry(...)) with
the stage's defaults (k 1.7, half_gap 5 mm, frames_per_call 4096): environment mesh and Open3D scene
build, place_points, float32 conversion, compute_signed_distance, contact_probability. Raw:
open3d.t.geometry.RaycastingScene.compute_signed_distance (same nthreads / nsamples) on the same points,
already placed and already a float32 Open3D tensor, on a scene built outside the timed region.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench._common import compare, measure, record, row, spec, tool

FRAMES = 3000
TARGET = 0.8  # ours / raw points per second
CASES = (("label_prob", "scraper"), ("label_prob[peeler+carrot]", "peeler"))


def geometry(category: str, frames: int = FRAMES):  # -> EpisodeGeometry
    from physics.labels import EpisodeGeometry

    rec = record(category)
    reps = -(-frames // rec.n_frames)
    poses = np.tile(rec.tool_pose, (reps, 1))[:frames]
    env = spec_env(category)
    return EpisodeGeometry(tool(category).points.astype(np.float64), poses, env.to_vector())


def spec_env(category: str):  # -> Environment of the category's default episode
    return spec(category).environment


def run() -> dict[str, Any]:
    import open3d as o3d

    from physics.environment import Environment
    from physics.labels import EnvironmentSDF, contact_probability, episode_probabilities, place_points

    rows, cases = [], {}
    for name, cat in CASES:
        geo = geometry(cat)
        n_points = geo.poses.shape[0] * geo.points_tool.shape[0]
        sdf = EnvironmentSDF.from_environment(spec_env(cat))  # default nsamples / nthreads, like episode_sdf
        scene = o3d.t.geometry.RaycastingScene()
        mesh = spec_env(cat).mesh()
        scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(mesh.faces, dtype=np.uint32)),
        )
        q = o3d.core.Tensor(
            np.ascontiguousarray(place_points(geo.points_tool, geo.poses).reshape(-1, 3), dtype=np.float32)
        )

        def raw(scene=scene, q=q, sdf=sdf) -> np.ndarray:
            return scene.compute_signed_distance(q, nthreads=sdf.nthreads, nsamples=sdf.nsamples).numpy()

        t_ours, t_raw = compare(lambda geo=geo: episode_probabilities(geo), raw, repeats=5, min_time=0.0)
        ours_pps, raw_pps = n_points / t_ours.wall, n_points / t_raw.wall
        # where ours spends it: the steps of episode_sdf / episode_probabilities, timed alone
        placed = place_points(geo.points_tool, geo.poses)
        s_vals = sdf.signed_distance(placed)
        parts = {
            "environment_mesh_and_scene": measure(
                lambda geo=geo: EnvironmentSDF.from_environment(Environment.from_vector(geo.environment)),
                repeats=3,
                min_time=0.05,
            ).wall,
            "place_points": measure(
                lambda geo=geo: place_points(geo.points_tool, geo.poses), repeats=3, min_time=0.1
            ).wall,
            "signed_distance_incl_float32_in_float64_out": measure(
                lambda p=placed, sdf=sdf: sdf.signed_distance(p), repeats=1, min_time=0.0
            ).wall,
            "contact_probability": measure(lambda v=s_vals: contact_probability(v), repeats=3, min_time=0.1).wall,
        }
        rows.append(row(name, "points/s", ours_pps, raw_pps, target=TARGET))
        cases[name] = {
            "category": cat,
            "frames": int(geo.poses.shape[0]),
            "points_per_frame": int(geo.points_tool.shape[0]),
            "points": n_points,
            "environment_triangles": int(len(mesh.faces)),
            "ours_points_per_s": ours_pps,
            "raw_points_per_s": raw_pps,
            "ours_s": t_ours.wall,
            "raw_s": t_raw.wall,
            "ours_breakdown_ms": {k: 1e3 * v for k, v in parts.items()},
            "timing": {"ours": t_ours.as_dict(), "raw": t_raw.as_dict()},
        }
    return {
        "rows": rows,
        "cases": cases,
        "target": f"ours / raw >= {TARGET}",
        "note": "ratio = ours / raw points per second (wall clock; Open3D uses all cores, nthreads=0)",
    }
