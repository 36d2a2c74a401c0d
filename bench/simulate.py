"""simulate: recorded frames/s of physics.scene.simulate_episode against bare pybullet stepping.

Ours: simulate_episode(tool, spec) end to end (client connect, world build, the per-step pad coupling and
hand integration in Python, contact reads per frame, record assembly) for the first default episode of
each category. Raw: physics.scene.bare_step_rate on the same scene (same tool hulls, environment,
solver settings; no pad forces, no recording) over the same number of internal steps, converted to the
equivalent recorded frames/s = steps/s / (physics_hz * substeps / record_hz).
"""

from __future__ import annotations

from typing import Any

from bench._common import measure, median_of, row, spec, tool

CATEGORIES = ("scraper", "crayon", "peeler")
REPEATS = 5
BARE_REPEATS = 5


def run() -> dict[str, Any]:
    from physics.scene import SceneConfig, bare_step_rate, simulate_episode

    cfg = SceneConfig()
    spf = cfg.steps_per_frame  # internal steps per recorded frame (32 by default)
    per_category: dict[str, Any] = {}
    rows = []
    total_frames = total_ours_s = total_raw_s = 0.0
    for cat in CATEGORIES:
        t, s = tool(cat), spec(cat)
        rec_box: list = []

        def episode(t=t, s=s, rec_box=rec_box) -> None:
            rec_box[:] = [simulate_episode(t, s, cfg)]

        timing = measure(episode, repeats=REPEATS, min_time=0.0)
        frames = rec_box[0].n_frames
        steps = (frames - 1) * spf
        bare_step_rate(t, s, cfg, steps=steps)  # warm-up
        rates = [bare_step_rate(t, s, cfg, steps=steps) for _ in range(BARE_REPEATS)]
        rate = median_of(rates)
        ours_fps = frames / timing.wall
        raw_fps = rate / spf
        total_frames += frames
        total_ours_s += timing.wall
        total_raw_s += frames / raw_fps
        per_category[cat] = {
            "task": s.task,
            "frames_per_episode": frames,
            "internal_steps": steps,
            "contacts": int(len(rec_box[0].contact_normal_force)),
            "seconds_per_episode": timing.wall,
            "frames_per_s": ours_fps,
            "bare_steps_per_s": rate,
            "bare_steps_per_s_samples": rates,
            "bare_equivalent_frames_per_s": raw_fps,
            "ratio": ours_fps / raw_fps,
            "timing": timing.as_dict(),
        }
        rows.append(row(f"simulate[{cat}]", "frames/s", ours_fps, raw_fps))
    rows.insert(0, row("simulate", "frames/s", total_frames / total_ours_s, total_frames / total_raw_s))
    return {
        "rows": rows,
        "steps_per_frame": spf,
        "physics_hz": cfg.physics_hz,
        "substeps": cfg.substeps,
        "record_hz": cfg.record_hz,
        "per_category": per_category,
        "note": "ratio = ours / raw frames per second; the aggregate row pools all categories' frames and seconds",
    }
