"""Stage `rollout`: every trained policy variant in closed loop on scraping → artifacts/policy/metrics.json,
trials.json.

The trials are drawn once and met by every policy (paired): `policy.rollout.seen_trials` on the demonstrated
scrapers and `unseen_trials` on the next `unseen_tools` scrapers of tools.zarr, at table heights the demos lack,
in the measurement world. Beside the variants: the expert (privileged, the upper bound) and `blind`, the demos'
mean action sequence replayed whatever the policy sees (a policy that ignores its observation). At every control
step a contact-field variant runs its model on the rig's marker stream (the SCField the policy sees next).
Metrics per policy and split: SR with its Wilson interval, Eff, Eff Norm (Table III), McNemar's exact p of
scfields against each. docs/policy.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from learning.policy.agent import PolicyAgent
from learning.policy.diffusion import load_policy
from learning.policy.features import POLICY_VARIANTS
from learning.policy.rollout import live_inputs, mean_actions, records, table
from learning.train import torch_threads
from physics.policy_env.scrape import ScrapeConfig, ScrapeTrial, draw_trial, run_trial, scripted_policy, table_plan
from physics.policy_env.sensing import RigView
from physics.rig import ScanModel, scan_tool
from physics.scene import SceneConfig
from physics.tools import ToolGeometry
from pipeline.context import StageContext
from pipeline.errors import UserError
from schemas.base import config_from
from schemas.params.policy import PolicyParams
from stages.demos import policy_world, scrapers
from stages.train_policy import device_of, field_for, needs_model, scan_parts

#: the stage's random streams: each tool's scan, each trial's initial state, each trial's contact-field clouds, the
#: order of each split's tables
RNG_STREAMS = {"scan": 0, "trial": 10_000, "field": 20_000, "tables": 30_000}
SPLITS = ("seen", "unseen")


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
    if len(tools) < n_seen + (n_unseen if p.rollout.unseen_trials else 0):
        raise UserError(
            f"rollout: policy.rollout.unseen_tools: expected at most {len(tools) - n_seen} (the scrapers "
            f"of tools.zarr after the {n_seen} seen ones), found {n_unseen}"
        )
    groups = {"seen": tools[:n_seen], "unseen": tools[n_seen : n_seen + n_unseen]}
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
        scale = float(ctx.read_json("calibration")["scale"])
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
        lp = ctx.params.label_prob
        for name in p.variants:
            variant = POLICY_VARIANTS[name]
            policy, doc = load_policy(ctx.read_variant_dir("policy_model", name), device)
            outcomes = []
            for k, (_, tool, trial, parts) in enumerate(plan):
                field = (
                    field_for(ctx.read_variant_dir("model", variant.field), ctx.rng("field", k), ctx.params.train)
                    if needs_model(variant)
                    else None
                )
                oracle = (lp.k, lp.half_gap) if variant.field == "oracle" else None
                agent = PolicyAgent(
                    policy,
                    variant,
                    live_inputs(trial, parts, tool.grasp_half_gap, scale, oracle),
                    field,
                    int(doc["n_action"]),
                    trial.seed,
                )
                outcomes.append(run_trial(tool, trial, cfg, task, view, agent))
            per_policy[name] = records(outcomes, trials, splits, max_blade)
    reference = "scfields" if "scfields" in p.variants else p.variants[0]
    ctx.write_json("policy_metrics", {"scrape": table(per_policy, reference, SPLITS)})
    ctx.write_json("policy_trials", {"scrape": per_policy})
