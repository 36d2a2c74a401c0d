"""Shared helpers of the benchmarks: timing, machine description, realistic inputs, result rows.

House rule: a benchmark reports a RATIO of our throughput against the raw library call measured in the
same process, in the same run, on the same data; absolute numbers are context only. Timing: a warm-up
call, then the median of several repeats (each repeat loops the call until it lasts at least `min_time`,
so short calls are not dominated by the clock), with time.perf_counter (wall) and time.process_time
(CPU of the whole process, all threads: frames per CPU-second is the per-core throughput).
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np

SEED = 0  # params.yaml's default seed: the same tools and episodes the default pipeline run makes
TABLE_HEIGHTS = (0.0, 0.02, 0.04)  # params.yaml episodes.table_heights


# ---------------------------------------------------------------------------------------------
# timing
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Timing:
    """Seconds per call: median over repeats of wall (perf_counter) and CPU (process_time) time."""

    wall: float
    cpu: float
    repeats: int
    inner: int  # calls per repeat
    samples: tuple[float, ...] = field(default=())  # wall seconds per call, one per repeat

    def as_dict(self) -> dict[str, Any]:
        return {
            "wall_s": self.wall,
            "cpu_s": self.cpu,
            "repeats": self.repeats,
            "calls_per_repeat": self.inner,
            "wall_samples_s": list(self.samples),
        }


def measure(fn: Callable[[], Any], *, repeats: int = 5, min_time: float = 0.2, max_inner: int = 10_000) -> Timing:
    """Warm-up call, then `repeats` repeats of `inner` calls each (inner sized from the warm-up so a repeat
    lasts >= min_time); returns the median seconds per call."""
    t0 = time.perf_counter()
    fn()  # warm-up: caches, compilations, page faults
    first = time.perf_counter() - t0
    inner = int(min(max(1, math.ceil(min_time / max(first, 1e-9))), max_inner))
    walls, cpus = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        for _ in range(inner):
            fn()
        w1, c1 = time.perf_counter(), time.process_time()
        walls.append((w1 - w0) / inner)
        cpus.append((c1 - c0) / inner)
    return Timing(statistics.median(walls), statistics.median(cpus), repeats, inner, tuple(walls))


def compare(
    ours: Callable[[], Any], raw: Callable[[], Any], *, repeats: int = 5, min_time: float = 0.2
) -> tuple[Timing, Timing]:
    """Like measure() for both, but the repeats alternate ours / raw, so load from other processes on the
    shared cores drifts into both medians alike instead of into whichever ran during a busy spell."""

    def inner_for(fn: Callable[[], Any]) -> int:
        t0 = time.perf_counter()
        fn()  # warm-up
        return int(min(max(1, math.ceil(min_time / max(time.perf_counter() - t0, 1e-9))), 10_000))

    n_ours, n_raw = inner_for(ours), inner_for(raw)
    samples: dict[int, tuple[list[float], list[float]]] = {0: ([], []), 1: ([], [])}
    for i in range(repeats):
        order = ((0, ours, n_ours), (1, raw, n_raw)) if i % 2 == 0 else ((1, raw, n_raw), (0, ours, n_ours))
        for key, fn, n in order:
            c0, w0 = time.process_time(), time.perf_counter()
            for _ in range(n):
                fn()
            w1, c1 = time.perf_counter(), time.process_time()
            samples[key][0].append((w1 - w0) / n)
            samples[key][1].append((c1 - c0) / n)
    out = []
    for key, n in ((0, n_ours), (1, n_raw)):
        walls, cpus = samples[key]
        out.append(Timing(statistics.median(walls), statistics.median(cpus), repeats, n, tuple(walls)))
    return out[0], out[1]


def median_of(values: list[float]) -> float:
    return float(statistics.median(values))


# ---------------------------------------------------------------------------------------------
# machine
# ---------------------------------------------------------------------------------------------


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    import numpy

    return {
        "cpu": cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "cpu_count": os.cpu_count(),
        "usable_cpus": affinity,
        "loadavg_1_5_15": load,
    }


# ---------------------------------------------------------------------------------------------
# result rows
# ---------------------------------------------------------------------------------------------


def row(
    name: str, unit: str, ours: float, raw: float, *, higher_is_better: bool = True, target: float | None = None
) -> dict[str, Any]:
    """One table line. ratio = ours / raw (throughputs: >= target is good; times: <= target is good)."""
    ratio = ours / raw if raw else float("nan")
    if target is None:
        met, target_text = None, ""
    elif higher_is_better:
        met, target_text = bool(ratio >= target), f">= {target:g}"
    else:
        met, target_text = bool(ratio <= target), f"<= {target:g}"
    return {
        "name": name,
        "unit": unit,
        "ours": ours,
        "raw": raw,
        "ratio": ratio,
        "higher_is_better": higher_is_better,
        "target": target,
        "target_text": target_text,
        "target_met": met,
    }


# ---------------------------------------------------------------------------------------------
# realistic inputs: the default pipeline's tools and episodes (seed 0), built once per process
# ---------------------------------------------------------------------------------------------


@cache
def tool(category: str):  # -> physics.tools.ToolGeometry
    """The first tool of the category as the `tools` stage draws it (ToolsParams() defaults, seed 0)."""
    from physics.tools import CATEGORIES, ToolRequest, generate_tool
    from pipeline.runtime import item_rng
    from schemas.params.tools import ToolsParams

    p = ToolsParams()
    index = CATEGORIES.index(category) * p.per_category  # the stage orders tools category by category
    return generate_tool(
        ToolRequest(
            category=category,
            ranges=getattr(p, category).model_dump(),
            density=getattr(p.density, category),
            grasp_fraction=p.grasp_fraction,
            n_points=p.points,
            n_dense=p.dense_samples,
            rng=item_rng(SEED, "tools", index),
        )
    )


@cache
def spec(category: str):  # -> physics.scene.EpisodeSpec
    """The tool's first episode as the `simulate` stage draws it (default SceneConfig, seed 0)."""
    from physics.environment import draw_environment
    from physics.scene import SceneConfig, draw_episode
    from physics.tools import CATEGORIES
    from pipeline.runtime import item_rng
    from schemas.params.tools import ToolsParams

    per_tool = 2  # params.yaml episodes.per_tool: episode index of the tool's first episode
    index = CATEGORIES.index(category) * ToolsParams().per_category * per_tool
    rng = item_rng(SEED, "simulate", index)
    env = draw_environment(category, TABLE_HEIGHTS, rng)
    return draw_episode(category, tool(category), env, rng, SceneConfig())


@cache
def record(category: str):  # -> physics.scene.EpisodeRecord
    from physics.scene import SceneConfig
    from physics.simulation import simulate_episode

    return simulate_episode(tool(category), spec(category), SceneConfig())


def fmt(x: float) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    a = abs(x)
    if a >= 1e9:
        return f"{x:.3g}"
    if a >= 100:
        return f"{x:,.0f}"
    if a >= 10:
        return f"{x:.1f}"
    return f"{x:.3g}"


def seeded(seed: int = 12345) -> np.random.Generator:
    return np.random.default_rng(seed)
