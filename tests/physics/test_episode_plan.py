"""The sim episode plan: every tool's episodes in order, each drawn from its own generator alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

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


def test_hovering_scrapers_hover_at_their_own_draws_and_nothing_else_moves(tiny_tools: Path) -> None:
    from physics.episode_plan import hovering_scrapers
    from physics.scene import plan_trajectories

    art = open_artifact(tiny_tools, TOOLS)
    tools = [tool_geometry(art, i) for i in range(len(art.numpy("category")))]
    n = 2 * len(tools)
    plan = plan_episodes(tools, SceneConfig(), (0.0, 0.02), 2, [np.random.default_rng(s) for s in range(n)])
    hover = hovering_scrapers(plan, tools, (0.004, 0.01), [np.random.default_rng(100 + e) for e in range(n)])
    scrapers = [e for e, (_, s) in enumerate(plan) if s.category == "scraper"]
    assert scrapers and len(scrapers) < n  # the tiny tool set has other categories too
    for e, ((i, spec), (j, hovered)) in enumerate(zip(plan, hover, strict=True)):
        assert i == j
        if e not in scrapers:
            assert hovered is spec  # untouched
            continue
        want = float(np.random.default_rng(100 + e).uniform(0.004, 0.01))  # episode e's own stream
        assert hovered.hover_height == want and spec.hover_height == 0.0
        assert hovered.duration == plan_trajectories(tools[i], hovered)[1].duration > spec.duration  # glides longer
        assert hovered.environment == spec.environment and hovered.tilt == spec.tilt  # every other draw kept


def test_scraper_hover_range_is_checked() -> None:
    from pydantic import ValidationError

    from schemas.params.scene import EpisodesParams

    assert EpisodesParams().scraper_hover is None  # the paper's episodes by default
    assert EpisodesParams(scraper_hover=(0.004, 0.01)).scraper_hover == (0.004, 0.01)
    with pytest.raises(ValidationError, match="low <= high"):
        EpisodesParams(scraper_hover=(0.01, 0.004))
    with pytest.raises(ValidationError):
        EpisodesParams(scraper_hover=(0.0, 0.004))
