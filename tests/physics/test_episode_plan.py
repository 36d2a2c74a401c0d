"""The sim episode plan: every tool's episodes in order, each drawn from its own generator alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from physics.episode_plan import plan_episodes
from physics.scene import SceneConfig
from pipeline.store import open_artifact
from schemas.tools import TOOLS
from stages.tools_codec import tool_geometry


def test_each_episode_draws_from_its_own_generator(tiny_tools: Path) -> None:
    art = open_artifact(tiny_tools, TOOLS)
    tools = [tool_geometry(art, i) for i in range(len(art.numpy("category")))]
    n = 2 * len(tools)

    def plan(seeds: list[int]) -> list:
        return plan_episodes(tools, SceneConfig(), (0.0, 0.02), 2, [np.random.default_rng(s) for s in seeds])

    once, again, other = plan(list(range(n))), plan(list(range(n))), plan([*range(n - 1), 999])
    assert [i for i, _ in once] == [i for i in range(len(tools)) for _ in range(2)]
    assert [s.category for _, s in once] == [t.category for t in tools for _ in range(2)]
    assert once == again
    assert once[:-1] == other[:-1] and once[-1] != other[-1]  # another last generator moves the last episode only
