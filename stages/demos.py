"""Stage `demos`: the scripted expert's closed-loop demonstrations in the measurement world → policy/demos.zarr.

Each demonstration is a scraping trial (physics.policy_env.scrape) on one of the first `policy.demos.seen_tools`
scrapers of tools.zarr, at a table height of `policy.demos.table_heights` (each as often, in a drawn order), in
the world `measure.world` names: its scene (pads, gains), its sensor (hidden effects, gain error, noise), its rig
(pose error, one-sided scans, the table measured with its error). The expert reads the world's truth; the
recording keeps what the rig reported and, apart, the truth. docs/policy.md.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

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
from physics.rig import ScanModel, scan_tool
from physics.scene import SceneConfig
from physics.stats import wilson_interval
from physics.tools import CATEGORIES, ToolGeometry
from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.runtime import map_items
from pipeline.store import Artifact, ArtifactWriter
from schemas.base import config_from
from schemas.params import MeasureParams
from schemas.params.policy import PolicyParams
from stages.common import scene_config
from stages.tools_codec import tool_geometry
from stages.worlds import load_world

#: the stage's random streams: each tool's scan, each demonstration's initial state, the order of the tables
RNG_STREAMS = {"scan": 0, "trial": 10_000, "tables": 20_000}


def scrapers(art: Artifact) -> list[tuple[int, ToolGeometry]]:
    """(index in tools.zarr, geometry) of every scraper of the tools artifact, in order."""
    cats = art.numpy("category")
    return [(i, tool_geometry(art, i)) for i in np.flatnonzero(cats == CATEGORIES.index("scraper"))]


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


def run(ctx: StageContext) -> None:
    p = ctx.section_as(PolicyParams)
    world_name, cfg, view, scan_model = policy_world(ctx.params.measure, p, ctx.root)
    task = config_from(ScrapeConfig, p.scrape)
    tools = scrapers(ctx.read("tools"))
    if len(tools) < p.demos.seen_tools:
        raise UserError(
            f"demos: policy.demos.seen_tools: expected at most the {len(tools)} scrapers of tools.zarr, "
            f"found {p.demos.seen_tools}"
        )
    seen = tools[: p.demos.seen_tools]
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
    ctx.write_json("policy_demo_metrics", metrics)


def write_demos(
    w: ArtifactWriter,
    plan: list[tuple[ToolGeometry, ScrapeTrial, np.ndarray]],
    outcomes: list[ScrapeOutcome],
    world: str,
    cfg: SceneConfig,
    task: ScrapeConfig,
    seen: list[int],
) -> dict[str, Any]:
    """The demonstrations into their artifact; returns the expert's scores (the first line of Table III)."""
    frames = np.cumsum([0] + [len(o.t) for o in outcomes])
    steps = np.cumsum([0] + [o.steps for o in outcomes])
    for name in ("t", "hand_pose", "tool_pose", "markers", "true_tool_pose"):
        w.write(name, np.concatenate([getattr(o, name) for o in outcomes]))
    w.write("true_force", np.concatenate([o.force_path for o in outcomes]))
    w.write("step_frame", np.concatenate([o.step_frame + f for o, f in zip(outcomes, frames[:-1], strict=True)]))
    w.write("command_pose", np.concatenate([o.command_pose for o in outcomes]))
    w.write("action", np.concatenate([o.actions for o in outcomes]))
    w.write("frame_start", frames[:-1])
    w.write("frame_stop", frames[1:])
    w.write("step_start", steps[:-1])
    w.write("step_stop", steps[1:])
    trials = [tr for _, tr, _ in plan]
    w.write("tool", np.array([tr.tool_index for tr in trials], dtype=np.int64))
    w.write("table_z", np.array([tr.table_z for tr in trials]))
    w.write("table_observed", np.array([tr.table_observed for tr in trials]))
    w.write("grasp_half_gap", np.array([t.grasp_half_gap for t, _, _ in plan]))
    w.write("scan_points", np.stack([tr.scan_points for tr in trials]).astype(np.float32))
    w.write("scan_part", np.stack([part for _, _, part in plan]).astype(np.int8))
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
