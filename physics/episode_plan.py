"""The sim episodes of a tool set: `per_tool` episodes of every tool, each drawn from its own generator."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from physics.environment import draw_environment
from physics.scene import EpisodeSpec, SceneConfig, draw_episode, with_hover
from physics.tools import ToolGeometry


def plan_episodes(
    tools: Sequence[ToolGeometry],
    cfg: SceneConfig,
    table_heights: tuple[float, ...],
    per_tool: int,
    rngs: Sequence[np.random.Generator],
) -> list[tuple[int, EpisodeSpec]]:
    """(tool index, spec) of every episode; tool i's k-th episode draws its environment and then its spec from
    rngs[i * per_tool + k] alone, so an episode's draws do not depend on the others'."""
    plan = []
    for i, tool in enumerate(tools):
        for k in range(per_tool):
            rng = rngs[i * per_tool + k]
            env = draw_environment(tool.category, table_heights, rng)
            plan.append((i, draw_episode(tool.category, tool, env, rng, cfg)))
    return plan


def hovering_scrapers(
    plan: Sequence[tuple[int, EpisodeSpec]],
    tools: Sequence[ToolGeometry],
    clearance: tuple[float, float],
    rngs: Sequence[np.random.Generator],
) -> list[tuple[int, EpisodeSpec]]:
    """The plan with every scraper stroke lifting and hovering (physics.tasks) at a clearance drawn uniformly from
    `clearance` by rngs[e], episode e's own stream: the other episodes, and every other draw, stay as they were."""
    lo, hi = clearance
    return [
        (i, with_hover(spec, tools[i], float(rngs[e].uniform(lo, hi))) if spec.category == "scraper" else spec)
        for e, (i, spec) in enumerate(plan)
    ]
