"""Stage `demos`: the scripted experts' closed-loop demonstrations in the measurement world → policy/demos.zarr
(scraping), policy/task_demos.zarr (drawing and peeling, where policy.tasks lists them; empty otherwise).

Each scraping demonstration is a trial (physics.policy_env.scrape) on one of the first `policy.demos.seen_tools`
scrapers of tools.zarr, at a table height of `policy.demos.table_heights` (each as often, in a drawn order), in
the world `measure.world` names: its scene (pads, gains), its sensor (hidden effects, gain error, noise), its rig
(pose error, one-sided scans, the table measured with its error). The expert reads the world's truth; the
recording keeps what the rig reported and, apart, the truth. A drawing or peeling demonstration is the same on
the first `seen_tools` crayons or peelers, `policy.<task>.episodes` of them (physics.policy_env.draw, .peel).
docs/policy.md.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from physics.policy_env.peel import SCAN_AROUND, SCAN_RINGS
from physics.policy_env.scrape import (
    ScrapeConfig,
    ScrapeOutcome,
    ScrapeTrial,
    draw_trial,
    eff_norm,
    run_trial,
    table_plan,
)
from physics.policy_env.sensing import RigView, rig_view
from physics.policy_env.tasks import TASKS
from physics.rig import ScanModel, scan_tool
from physics.scene import SceneConfig
from physics.stats import percentile_interval, resample, wilson_interval
from physics.tools import CATEGORIES, ToolGeometry
from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.runtime import map_items
from pipeline.store import Artifact, ArtifactWriter
from schemas.base import config_from
from schemas.params import MeasureParams
from schemas.params.policy import PolicyParams
from schemas.policy import TASK_DEMO_TASKS
from stages.common import scene_config
from stages.tools_codec import tool_geometry
from stages.worlds import load_world

#: the stage's random streams: each tool's scan, each demonstration's initial state, the order of the tables; per
#: task beyond scraping the same three, named after it
RNG_STREAMS = {
    "scan": 0,
    "trial": 10_000,
    "tables": 20_000,
    "bootstrap": 25_000,
    **{
        f"{t}_{s}": 30_000 * (1 + n) + 10_000 * k
        for n, t in enumerate(TASK_DEMO_TASKS)
        for k, s in enumerate(("scan", "trial", "tables"))
    },
}
SCAN_POINTS = SCAN_RINGS * SCAN_AROUND  # the rig's points of a carrot
BOOTSTRAP_DRAWS = 2000  # resamples of the trials for a continuous metric's interval


def tools_of(art: Artifact, category: str) -> list[tuple[int, ToolGeometry]]:
    """(index in tools.zarr, geometry) of every tool of a category of the tools artifact, in order."""
    cats = art.numpy("category")
    return [(i, tool_geometry(art, i)) for i in np.flatnonzero(cats == CATEGORIES.index(category))]


def scrapers(art: Artifact) -> list[tuple[int, ToolGeometry]]:
    """(index in tools.zarr, geometry) of every scraper of the tools artifact, in order."""
    return tools_of(art, "scraper")


def mean_interval(values: np.ndarray, rng: np.random.Generator) -> tuple[float, float, float]:
    """(mean, lo, hi): a continuous metric's mean over trials with its bootstrap 95 % interval (trials resampled)."""
    v = np.asarray(values, dtype=np.float64)
    if not len(v):
        return 0.0, 0.0, 0.0
    lo, hi = percentile_interval(v[resample(len(v), BOOTSTRAP_DRAWS, rng)].mean(axis=1))
    return float(v.mean()), lo, hi


def rate(flags: list[bool] | np.ndarray) -> dict[str, Any]:
    """A rate over trials with its Wilson 95 % interval."""
    ok = np.asarray(flags, dtype=bool)
    lo, hi = wilson_interval(int(ok.sum()), len(ok)) if len(ok) else (0.0, 1.0)
    return {"rate": round(float(ok.mean()) if len(ok) else 0.0, 6), "lo": round(lo, 6), "hi": round(hi, 6)}


def task_scores(task: str, outcomes: list[Any], rng: np.random.Generator) -> dict[str, Any]:
    """Table IV's (draw) or Table V's (peel) scores of a set of trials: rates with Wilson intervals, continuous
    metrics with bootstrap intervals."""
    out: dict[str, Any] = {"trials": len(outcomes), "success": rate([o.success for o in outcomes])}
    out["slipped"] = int(np.sum([o.slipped for o in outcomes]))
    if task == "draw":
        out["snap"] = rate([o.snapped for o in outcomes])
        continuous = {"consistency": [o.consistency for o in outcomes]}
    else:
        out["contact"] = rate([o.contact for o in outcomes])
        out["cut_in"] = rate([o.cut_in for o in outcomes])
        continuous = {"peel_length": [o.peel_length for o in outcomes]}
    for name, values in continuous.items():
        mean, lo, hi = mean_interval(np.array(values), rng)
        out[name] = {"mean": round(mean, 6), "lo": round(lo, 6), "hi": round(hi, 6)}
    return out


def policy_world(measure: MeasureParams, p: PolicyParams, root: Path) -> tuple[str, SceneConfig, RigView, ScanModel]:
    """The measurement world's scene (closed-loop solver iterations), sensor and rig, and its scan model."""
    if measure.source != "world":
        raise UserError(
            "demos: measure.source: expected 'world' (closed-loop trials run in a synthetic world), "
            f"found {measure.source!r}"
        )
    world = load_world(measure.world, root)
    cfg = dataclasses.replace(scene_config(world.scene), solver_iterations=p.demos.solver_iterations)
    return world.name, cfg, rig_view(world), ScanModel(**world.rig.scan.model_dump())


def _demo(item: tuple[ToolGeometry, ScrapeTrial], cfg: SceneConfig, task: ScrapeConfig, view: RigView) -> ScrapeOutcome:
    tool, trial = item
    return run_trial(tool, trial, cfg, task, view)


def _task_demo(item: tuple[str, ToolGeometry, Any], cfg: SceneConfig, configs: dict[str, Any], view: RigView) -> Any:
    name, tool, trial = item
    return TASKS[name].run_trial(tool, trial, cfg, configs[name], view)


def plan_task(
    name: str,
    tools: list[tuple[int, ToolGeometry]],
    count: int,
    heights: tuple[float, ...],
    p: PolicyParams,
    cfg: SceneConfig,
    view: RigView,
    scan_model: ScanModel,
    rng: Any,
    prefix: str,
) -> list[tuple[ToolGeometry, Any, np.ndarray]]:
    """`count` trials of a task round robin over `tools`, at `heights` each as often in a drawn order, (tool,
    trial, the scan's parts); `rng(stream, i)` is item i of the stage's stream `prefix + stream`."""
    kind = TASKS[name]
    task = config_from(kind.config, getattr(p, name))
    scans = [scan_tool(t, scan_model, rng(prefix + "scan", k)) for k, (_, t) in enumerate(tools)]
    tables = table_plan(heights, count, rng(prefix + "tables", 0))
    plan = []
    for e in range(count):
        k = e % len(tools)
        index, tool = tools[k]
        trial = kind.draw_trial(tool, int(index), tables[e], rng(prefix + "trial", e), cfg, task, view, scans[k].points)
        plan.append((tool, trial, scans[k].part))
    return plan


def seen_tools(art: Artifact, category: str, count: int) -> list[tuple[int, ToolGeometry]]:
    tools = tools_of(art, category)
    if len(tools) < count:
        raise UserError(
            f"demos: policy.demos.seen_tools: expected at most the {len(tools)} {category}s of tools.zarr, "
            f"found {count}"
        )
    return tools[:count]


def run(ctx: StageContext) -> None:
    p = ctx.section_as(PolicyParams)
    world_name, cfg, view, scan_model = policy_world(ctx.params.measure, p, ctx.root)
    task = config_from(ScrapeConfig, p.scrape)
    art = ctx.read("tools")
    seen = seen_tools(art, "scraper", p.demos.seen_tools)
    scans = [scan_tool(t, scan_model, ctx.rng("scan", k)) for k, (_, t) in enumerate(seen)]
    plan = []
    tables = table_plan(tuple(p.demos.table_heights), p.demos.episodes, ctx.rng("tables"))
    for e in range(p.demos.episodes):
        k = e % len(seen)
        index, tool = seen[k]
        trial = draw_trial(tool, int(index), tables[e], ctx.rng("trial", e), cfg, task, view, scans[k].points)
        plan.append((tool, trial, scans[k].part))
    outcomes = map_items(_demo, [(t, tr) for t, tr, _ in plan], label="demos", cfg=cfg, task=task, view=view)
    metrics = write_demos(ctx.writer("policy_demos"), plan, outcomes, world_name, cfg, task, [int(i) for i, _ in seen])
    runs: list[tuple[str, list[tuple[ToolGeometry, Any, np.ndarray]]]] = []
    for name in p.tasks[1:]:
        tools = seen_tools(art, TASKS[name].category, p.demos.seen_tools)
        count = getattr(p, name).episodes
        runs.append(
            (
                name,
                plan_task(
                    name, tools, count, tuple(p.demos.table_heights), p, cfg, view, scan_model, ctx.rng, f"{name}_"
                ),
            )
        )
    configs = {name: config_from(TASKS[name].config, getattr(p, name)) for name in p.tasks[1:]}
    items = [(name, tool, trial) for name, plan_ in runs for tool, trial, _ in plan_]
    done = map_items(_task_demo, items, label="task demos", cfg=cfg, configs=configs, view=view) if items else []
    per_task, at = [], 0
    for name, plan_ in runs:
        per_task.append((name, plan_, done[at : at + len(plan_)]))
        at += len(plan_)
        metrics[name] = task_scores(name, per_task[-1][2], ctx.rng("bootstrap", len(per_task)))
    write_task_demos(ctx.writer("policy_task_demos"), per_task, world_name, cfg, p)
    ctx.write_json("policy_demo_metrics", metrics)


def _rows(parts: list[np.ndarray], tail: tuple[int, ...], dtype: str = "float64") -> np.ndarray:
    """The demos' per-row arrays end to end; an empty artifact (no demo of the tasks asked for) has zero rows."""
    return np.concatenate(parts) if parts else np.zeros((0, *tail), dtype=dtype)


def write_record(w: ArtifactWriter, plan: list[tuple[ToolGeometry, Any, np.ndarray]], outcomes: list[Any]) -> None:
    """What every task's demonstrations record (schemas.policy: DEMOS' frame, step and demo rows)."""
    frames = np.cumsum([0] + [len(o.t) for o in outcomes])
    steps = np.cumsum([0] + [o.steps for o in outcomes])
    tails = {"t": (), "hand_pose": (7,), "tool_pose": (7,), "markers": (2, 63, 3), "true_tool_pose": (7,)}
    for name, tail in tails.items():
        w.write(name, _rows([getattr(o, name) for o in outcomes], tail, "float32" if name == "markers" else "float64"))
    w.write("true_force", _rows([o.force_path for o in outcomes], (3,)))
    w.write(
        "step_frame",
        _rows([o.step_frame + f for o, f in zip(outcomes, frames[:-1], strict=True)], (), "int64"),
    )
    w.write("command_pose", _rows([o.command_pose for o in outcomes], (7,)))
    w.write("action", _rows([o.actions for o in outcomes], (6,)))
    w.write("frame_start", frames[:-1])
    w.write("frame_stop", frames[1:])
    w.write("step_start", steps[:-1])
    w.write("step_stop", steps[1:])
    trials = [tr for _, tr, _ in plan]
    w.write("tool", np.array([tr.tool_index for tr in trials], dtype=np.int64))
    w.write("table_z", np.array([tr.table_z for tr in trials], dtype=np.float64))
    w.write("table_observed", np.array([tr.table_observed for tr in trials], dtype=np.float64))
    w.write("grasp_half_gap", np.array([t.grasp_half_gap for t, _, _ in plan], dtype=np.float64))
    # with no demo the scan's point count is unknown: one, since zarr cannot shard a zero-sized inner dimension
    points = [tr.scan_points[None] for tr in trials]
    w.write("scan_points", _rows(points, points[0].shape[1:] if points else (1, 3)).astype(np.float32))
    w.write("scan_part", _rows([part[None] for _, _, part in plan], (1,), "int8").astype(np.int8))


def write_task_demos(
    w: ArtifactWriter,
    runs: list[tuple[str, list[tuple[ToolGeometry, Any, np.ndarray]], list[Any]]],
    world: str,
    cfg: SceneConfig,
    p: PolicyParams,
) -> None:
    """The drawing and peeling demonstrations into their artifact, the tasks end to end (schemas.policy:
    TASK_DEMOS); an empty one where policy.tasks lists neither."""
    plan = [item for _, pl, _ in runs for item in pl]
    outcomes = [o for _, _, out in runs for o in out]
    write_record(w, plan, outcomes)
    names = [name for name, pl, _ in runs for _ in pl]
    trials = [tr for _, tr, _ in plan]

    def column(task: str, attr: str, empty: Any) -> list[Any]:
        return [getattr(o, attr) if n == task else empty for n, o in zip(names, outcomes, strict=True)]

    w.write("task", np.array([TASK_DEMO_TASKS.index(n) for n in names], dtype=np.int8))
    w.write("success", np.array([o.success for o in outcomes], dtype=bool))
    w.write("slipped", np.array([o.slipped for o in outcomes], dtype=bool))
    w.write("snapped", np.array(column("draw", "snapped", False), dtype=bool))
    w.write("consistency", np.array(column("draw", "consistency", 0.0), dtype=np.float64))
    crosses = [tr.cross if n == "draw" else np.zeros((2, 2, 2)) for n, tr in zip(names, trials, strict=True)]
    w.write("cross", np.array(crosses, dtype=np.float64).reshape(-1, 2, 2, 2))
    w.write("contact", np.array(column("peel", "contact", False), dtype=bool))
    w.write("cut_in", np.array(column("peel", "cut_in", False), dtype=bool))
    w.write("peel_length", np.array(column("peel", "peel_length", 0.0), dtype=np.float64))
    carrots, clouds = [], []
    for n, tr in zip(names, trials, strict=True):
        c = tr.carrot if n == "peel" else None
        carrots.append(np.zeros(7) if c is None else np.array([*c.start, *c.axis, c.length, c.radius, c.taper]))
        clouds.append(np.zeros((SCAN_POINTS, 3)) if c is None else tr.carrot_points)
    w.write("carrot", np.array(carrots, dtype=np.float64).reshape(-1, 7))
    w.write("carrot_points", np.array(clouds, dtype=np.float32).reshape(-1, SCAN_POINTS, 3))
    w.set_attrs(
        tasks=[name for name, _, _ in runs],
        world=world,
        control_hz={name: getattr(p, name).control_hz for name, _, _ in runs},
        record_hz=cfg.record_hz,
        seen_tools={name: sorted({int(tr.tool_index) for _, tr, _ in pl}) for name, pl, _ in runs},
        expert_success={name: round(float(np.mean([o.success for o in out])), 6) for name, _, out in runs},
    )


def write_demos(
    w: ArtifactWriter,
    plan: list[tuple[ToolGeometry, ScrapeTrial, np.ndarray]],
    outcomes: list[ScrapeOutcome],
    world: str,
    cfg: SceneConfig,
    task: ScrapeConfig,
    seen: list[int],
) -> dict[str, Any]:
    """The scraping demonstrations into their artifact; returns the expert's scores (the first line of Table III)."""
    write_record(w, plan, outcomes)
    for name in ("success", "reached", "slipped", "contact_share", "eff", "blade_width"):
        w.write(name, np.array([getattr(o, name) for o in outcomes]))
    success = [o.success for o in outcomes]
    w.set_attrs(
        task="scrape",
        world=world,
        control_hz=task.control_hz,
        record_hz=cfg.record_hz,
        seen_tools=seen,
        expert_success=round(float(np.mean(success)), 6),
    )
    lo, hi = wilson_interval(int(np.sum(success)), len(success))
    eff = np.array([o.eff for o in outcomes])
    # the expert bounds every policy from above: its scores are the first line of Table III
    return {
        "scrape": {
            "trials": len(success),
            "sr": round(float(np.mean(success)), 6),
            "sr_lo": round(lo, 6),
            "sr_hi": round(hi, 6),
            "eff": round(float(eff.mean()), 6),
            "eff_norm": round(float(eff_norm(eff, np.array([o.blade_width for o in outcomes])).mean()), 6),
            "slipped": int(np.sum([o.slipped for o in outcomes])),
        }
    }
