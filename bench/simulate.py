"""simulate: recorded frames/s of physics.simulation.simulate_episode against bare pybullet stepping.

Ours: simulate_episode(tool, spec) end to end (client connect, world build, the per-step pad coupling and
hand integration in Python, contact reads per frame, record assembly) for the first default episode of
each category, timed per call. Raw: physics.simulation.bare_step_rate on the same scene (same tool hulls, environment,
solver settings; no pad forces, no recording) over the same number of internal steps, converted to the
equivalent recorded frames/s = steps/s / (physics_hz * substeps / record_hz). The repeats of the two
alternate, both timed in CPU seconds (wall in the JSON); target ours/raw >= 0.5 per category.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from bench._common import median_of, row, spec, tool

CATEGORIES = ("scraper", "crayon", "peeler")
REPEATS = 5


def run() -> dict[str, Any]:
    from physics.scene import SceneConfig
    from physics.simulation import bare_step_rate, simulate_episode

    cfg = SceneConfig()
    spf = cfg.steps_per_frame  # internal steps per recorded frame (32 by default)
    per_category: dict[str, Any] = {}
    rows = []
    total_frames = total_ours_s = total_raw_s = 0.0
    for cat in CATEGORIES:
        t, s = tool(cat), spec(cat)
        rec = simulate_episode(t, s, cfg)  # warm-up (and numba's compile or cache load in this process)
        frames = rec.n_frames
        steps = (frames - 1) * spf
        bare_step_rate(t, s, cfg, steps=steps)  # warm-up
        walls: list[float] = []
        cpus: list[float] = []
        rates: list[float] = []
        wall_rates: list[float] = []
        # ours and raw alternate (and swap order every repeat), so load from other processes on the shared
        # cores lands on both medians alike; both sides are timed in CPU seconds of this (single-threaded)
        # process, which a busy neighbour inflates far less than wall time
        for k in range(REPEATS):
            for side in (0, 1) if k % 2 == 0 else (1, 0):
                if side == 0:
                    w0, c0 = time.perf_counter(), time.process_time()
                    simulate_episode(t, s, cfg)
                    cpus.append(time.process_time() - c0)
                    walls.append(time.perf_counter() - w0)
                else:
                    rates.append(bare_step_rate(t, s, cfg, steps=steps, clock=time.process_time))
                    wall_rates.append(bare_step_rate(t, s, cfg, steps=steps))
        wall, cpu = statistics.median(walls), statistics.median(cpus)
        rate = median_of(rates)
        ours_fps = frames / cpu
        raw_fps = rate / spf
        total_frames += frames
        total_ours_s += cpu
        total_raw_s += frames / raw_fps
        per_category[cat] = {
            "task": s.task,
            "frames_per_episode": frames,
            "internal_steps": steps,
            "contacts": int(len(rec.contact_normal_force)),
            "cpu_seconds_per_episode": cpu,
            "cpu_seconds_per_episode_samples": cpus,
            "wall_seconds_per_episode": wall,
            "wall_seconds_per_episode_samples": walls,
            "frames_per_cpu_s": ours_fps,
            "bare_steps_per_cpu_s": rate,
            "bare_steps_per_cpu_s_samples": rates,
            "bare_equivalent_frames_per_cpu_s": raw_fps,
            "ratio": ours_fps / raw_fps,
            "wall_ratio": (frames / wall) / (median_of(wall_rates) / spf),
        }
        rows.append(row(f"simulate[{cat}]", "frames/cpu-s", ours_fps, raw_fps, target=0.5))
    rows.insert(0, row("simulate", "frames/cpu-s", total_frames / total_ours_s, total_frames / total_raw_s, target=0.5))
    return {
        "rows": rows,
        "steps_per_frame": spf,
        "physics_hz": cfg.physics_hz,
        "substeps": cfg.substeps,
        "record_hz": cfg.record_hz,
        "per_category": per_category,
        "note": "ratio = ours / raw frames per second; the aggregate row pools all categories' frames and seconds",
    }
