"""Stage `rollout`: every trained policy variant in closed loop on scraping → artifacts/policy/metrics.json,
trials.json.

The trials are drawn once and met by every policy (paired): `policy.rollout.seen_trials` on the demonstrated
scrapers and `unseen_trials` on the next `unseen_tools` scrapers of tools.zarr, at table heights the demos lack,
in the measurement world. Beside the variants: the expert (privileged, the upper bound) and `blind`, the demos'
mean action sequence replayed whatever the policy sees (a policy that ignores its observation). At every control
step a contact-field variant runs its model on the rig's marker stream (the SCField the policy sees next); the
report's pair (scfields, vision-only) keeps its cloud at three fixed steps of every trial (trials.json's `frames`).
Metrics per policy and split: SR with its Wilson interval, Eff, Eff Norm (Table III), McNemar's exact p of
scfields against each. Drawing and peeling, where policy.tasks lists them, are rolled out the same way (paired
trials on seen and unseen crayons or peelers) by the expert, the blind baseline (their demos' mean actions) and
every variant's drawing or peeling policy (train-policy's <variant>/draw, <variant>/peel): Table IV's and V's rates
with Wilson intervals, their continuous metrics with bootstrap intervals, McNemar's p against scfields (the first
variant without it). docs/policy.md.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from learning.policy.agent import PolicyAgent
from learning.policy.diffusion import load_policy
from learning.policy.features import POLICY_VARIANTS
from learning.policy.frames import FRAME_POLICIES, field_frames, frame_steps
from learning.policy.rollout import live_inputs, mean_actions, records, table, trace
from learning.train import torch_threads
from physics.policy_env.scrape import ScrapeConfig, ScrapeTrial, draw_trial, run_trial, scripted_policy, table_plan
from physics.policy_env.sensing import RigView
from physics.policy_env.tasks import TASKS
from physics.rig import ScanModel, scan_tool
from physics.scene import SceneConfig
from physics.stats import mcnemar_exact
from physics.tools import ToolGeometry
from pipeline.context import StageContext
from pipeline.errors import UserError
from schemas.base import config_from
from schemas.params.policy import PolicyParams
from schemas.policy import TASK_DEMO_TASKS
from stages.datasets import check_model_calibration, marker_calibration
from stages.demos import plan_task, policy_world, scrapers, task_scores, tools_of
from stages.train_policy import POLICY_TASKS, device_of, field_for, needs_model, scan_parts

SPLITS = ("seen", "unseen")
#: the stage's random streams: each tool's scan, each trial's initial state, each trial's contact-field clouds, the
#: order of each split's tables, the continuous metrics' bootstrap; per task beyond scraping and split the first
#: three
RNG_STREAMS = {
    "scan": 0,
    "trial": 10_000,
    "field": 20_000,
    "tables": 30_000,
    "bootstrap": 35_000,
    # per task beyond scraping and split: its tools' scans, its trials, its tables' order
    **{
        f"{t}_{split}_{s}": 40_000 * (1 + n) + 20_000 * m + 5_000 * k
        for n, t in enumerate(TASK_DEMO_TASKS)
        for m, split in enumerate(SPLITS)
        for k, s in enumerate(("scan", "trial", "tables"))
    },
    # per task beyond scraping: each trial's contact-field clouds (a trained policy's, train_policy.POLICY_TASKS)
    **{f"{t}_field": 40_000 * (1 + n) + 15_000 for n, t in enumerate(TASK_DEMO_TASKS)},
}


def split_tools(tools: list[tuple[int, ToolGeometry]], p: PolicyParams, category: str) -> dict[str, list[Any]]:
    """The seen tools (the demos' first `seen_tools`) and the unseen ones (the next `unseen_tools`) of a category."""
    n_seen, n_unseen = p.demos.seen_tools, p.rollout.unseen_tools
    if len(tools) < n_seen + (n_unseen if p.rollout.unseen_trials else 0):
        raise UserError(
            f"rollout: policy.rollout.unseen_tools: expected at most {len(tools) - n_seen} (the {category}s "
            f"of tools.zarr after the {n_seen} seen ones), found {n_unseen}"
        )
    return {"seen": tools[:n_seen], "unseen": tools[n_seen : n_seen + n_unseen]}


def plan_trials(
    tools: list[tuple[int, ToolGeometry]],
    p: PolicyParams,
    cfg: SceneConfig,
    task: ScrapeConfig,
    view: RigView,
    scan_model: ScanModel,
    rng: Callable[[str, int], np.random.Generator],
) -> list[tuple[str, ToolGeometry, ScrapeTrial, np.ndarray]]:
    """Every trial every policy meets, (split, tool, trial, the scan's part one-hot): `rng(stream, i)` is item i of
    the stage's named stream."""
    n_seen, n_unseen = p.demos.seen_tools, p.rollout.unseen_tools
    groups = split_tools(tools, p, "scraper")
    scans = {i: scan_tool(t, scan_model, rng("scan", k)) for k, (i, t) in enumerate(tools[: n_seen + n_unseen])}
    plan = []
    for n, (split, count) in enumerate((("seen", p.rollout.seen_trials), ("unseen", p.rollout.unseen_trials))):
        tables = table_plan(tuple(p.rollout.table_heights), count, rng("tables", n))
        for j in range(count):
            index, tool = groups[split][j % len(groups[split])]
            trial = draw_trial(
                tool, int(index), tables[j], rng("trial", len(plan)), cfg, task, view, scans[index].points
            )
            plan.append((split, tool, trial, scan_parts(scans[index].part)))
    return plan


def run(ctx: StageContext) -> None:
    p = ctx.section_as(PolicyParams)
    with torch_threads(p.threads):
        _, cfg, view, scan_model = policy_world(ctx.params.measure, p, ctx.root)
        task = config_from(ScrapeConfig, p.scrape)
        plan = plan_trials(scrapers(ctx.read("tools")), p, cfg, task, view, scan_model, ctx.rng)
        trials, splits = [tr for _, _, tr, _ in plan], [s for s, _, _, _ in plan]
        max_blade = max(float(t.dims["blade_width"]) for _, t, _, _ in plan)
        demos = ctx.read("policy_demos")
        blind = mean_actions(demos.numpy("action"), demos.numpy("step_start"), demos.numpy("step_stop"))
        device = device_of(ctx.options.get("device"), p)
        per_policy: dict[str, list[dict[str, Any]]] = {}
        per_policy["expert"] = records(
            [run_trial(t, tr, cfg, task, view) for _, t, tr, _ in plan], trials, splits, max_blade
        )
        per_policy["blind"] = records(
            [run_trial(t, tr, cfg, task, view, scripted_policy(blind)) for _, t, tr, _ in plan],
            trials,
            splits,
            max_blade,
        )
        for name in p.variants:
            policy = load_policy(ctx.read_variant_dir("policy_model", name), device)
            steps = frame_steps(task.steps) if name in FRAME_POLICIES else ()
            runs = [
                run_agent(
                    agent_for(ctx, name, policy, tool, trial, parts, "field", k, steps),
                    partial(run_trial, tool, trial, cfg, task, view),
                )
                for k, (_, tool, trial, parts) in enumerate(plan)
            ]
            frames = [f for _, f in runs] if steps else None
            per_policy[name] = records([o for o, _ in runs], trials, splits, max_blade, frames)
        reference = "scfields" if "scfields" in p.variants else p.variants[0]
        metrics, per_trial = {"scrape": table(per_policy, reference, SPLITS)}, {"scrape": per_policy}
        for n, name in enumerate(p.tasks[1:]):  # a drawing policy acts under the same thread count
            metrics[name], per_trial[name] = roll_task(ctx, p, name, cfg, view, scan_model, n)
    ctx.write_json("policy_metrics", metrics)
    ctx.write_json("policy_trials", per_trial)


def agent_for(
    ctx: StageContext,
    name: str,
    policy: tuple[Any, dict[str, Any]],
    tool: ToolGeometry,
    trial: Any,
    parts: np.ndarray,
    stream: str,
    k: int,
    record: tuple[int, ...] = (),
) -> PolicyAgent:
    """Variant `name`'s trained policy (load_policy's (policy, config)) as the agent of trial `k`: its contact-field
    model drawing its clouds from item k of `stream`, the world's truth for oracle-cf; keeping its cloud at the
    control steps `record`."""
    variant = POLICY_VARIANTS[name]
    field = (
        field_for(ctx.read_variant_dir("model", variant.field), ctx.rng(stream, k), ctx.params.train)
        if needs_model(variant)
        else None
    )
    lp = ctx.params.label_prob
    oracle = (lp.k, lp.half_gap) if variant.field == "oracle" else None
    markers = marker_calibration(ctx.read_json("calibration"), ctx.params.train)
    if field is not None:
        check_model_calibration(field.model.config, markers, f"rollout: models/{variant.field}")
    inputs = live_inputs(trial, parts, tool.grasp_half_gap, markers, oracle)
    return PolicyAgent(policy[0], variant, inputs, field, int(policy[1]["n_action"]), trial.seed, record)


def run_agent(agent: PolicyAgent, run: Callable[[PolicyAgent], Any]) -> tuple[Any, list[dict[str, Any]]]:
    """A trial run by `agent` (`run` gives its outcome): (the outcome, the clouds the agent recorded as frames)."""
    outcome = run(agent)
    return outcome, field_frames(agent.variant, agent.frames, outcome.t[outcome.step_frame])


def task_record(
    name: str, split: str, trial: Any, o: Any, frames: list[dict[str, Any]] | None = None
) -> dict[str, Any]:
    """A drawing or peeling trial's record (Table IV's or V's columns per trial); `frames`: its recorded clouds,
    for the policies that record them."""
    row = {"split": split, "tool": trial.tool_index, "table_z": round(trial.table_z, 6), "success": o.success}
    if name == "draw":
        row |= {"snapped": o.snapped, "consistency": round(o.consistency, 6)}
    else:
        row |= {"contact": o.contact, "cut_in": o.cut_in, "peel_length": round(o.peel_length, 6)}
    row |= {"slipped": o.slipped, "steps": o.steps, "trace": trace(o)}
    return row if frames is None else row | {"frames": frames}


def roll_task(
    ctx: StageContext,
    p: PolicyParams,
    name: str,
    cfg: SceneConfig,
    view: RigView,
    scan_model: ScanModel,
    n: int,
) -> tuple[dict[str, Any], dict[str, list[dict[str, Any]]]]:
    """A task beyond scraping on paired trials by the expert, the blind baseline and every variant's policy of the
    task: (metrics per policy and split, per-trial records per policy)."""
    kind = TASKS[name]
    task = config_from(kind.config, getattr(p, name))
    tools = tools_of(ctx.read("tools"), kind.category)
    groups = split_tools(tools, p, kind.category)
    counts = {"seen": p.rollout.seen_trials, "unseen": p.rollout.unseen_trials}
    heights = tuple(p.rollout.table_heights)
    plan = [
        (split, tool, trial, part)
        for split in SPLITS
        if counts[split]
        for tool, trial, part in plan_task(
            name, groups[split], counts[split], heights, p, cfg, view, scan_model, ctx.rng, f"{name}_{split}_"
        )
    ]
    demos = ctx.read("policy_task_demos")
    mine = demos.numpy("task") == TASK_DEMO_TASKS.index(name)
    blind = mean_actions(demos.numpy("action"), demos.numpy("step_start")[mine], demos.numpy("step_stop")[mine])
    outcomes = {
        "expert": [kind.run_trial(t, tr, cfg, task, view) for _, t, tr, _ in plan],
        "blind": [kind.run_trial(t, tr, cfg, task, view, scripted_policy(blind)) for _, t, tr, _ in plan],
    }
    frames: dict[str, list[list[dict[str, Any]]]] = {}
    if name in POLICY_TASKS:
        device = device_of(ctx.options.get("device"), p)
        for variant in p.variants:
            policy = load_policy(ctx.read_variant_dir("policy_model", variant) / name, device)
            steps = frame_steps(task.steps) if variant in FRAME_POLICIES else ()
            runs = [
                run_agent(
                    agent_for(
                        ctx,
                        variant,
                        policy,
                        tool,
                        trial,
                        scan_parts(part, POLICY_TASKS[name]),
                        f"{name}_field",
                        k,
                        steps,
                    ),
                    partial(kind.run_trial, tool, trial, cfg, task, view),
                )
                for k, (_, tool, trial, part) in enumerate(plan)
            ]
            outcomes[variant] = [o for o, _ in runs]
            if steps:
                frames[variant] = [f for _, f in runs]
    # McNemar's p against scfields (or the first variant) as on scraping; against the expert where none was trained
    trained = [v for v in outcomes if v not in ("expert", "blind")]
    ref = ("scfields" if "scfields" in trained else trained[0]) if trained else "expert"
    metrics: dict[str, Any] = {}
    for k, (policy, outs) in enumerate(outcomes.items()):
        metrics[policy] = {}
        for m, split in enumerate((*SPLITS, "all")):
            pick = [i for i, (s, *_) in enumerate(plan) if split in ("all", s)]
            scores = task_scores(name, [outs[i] for i in pick], ctx.rng("bootstrap", 100 * n + 10 * k + m))
            if policy != ref:
                scores[f"p_vs_{ref}"] = round(
                    mcnemar_exact([outcomes[ref][i].success for i in pick], [outs[i].success for i in pick]), 6
                )
            metrics[policy][split] = scores
    records = {
        policy: [
            task_record(name, s, tr, o, frames[policy][i] if policy in frames else None)
            for i, ((s, _, tr, _), o) in enumerate(zip(plan, outs, strict=True))
        ]
        for policy, outs in outcomes.items()
    }
    return metrics, records
