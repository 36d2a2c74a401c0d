"""The sim episodes of a tool set: `per_tool` episodes of every tool, each drawn from its own generator."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from physics.environment import draw_environment
from physics.scene import EpisodeSpec, SceneConfig, draw_episode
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
