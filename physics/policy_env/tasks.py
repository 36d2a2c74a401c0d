"""The closed-loop tasks by name (policy.tasks): the tool category each is done with, its constants' dataclass, how
a trial is drawn and run. Every task's draw_trial and run_trial share scraping's signature and contract."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from physics.policy_env import draw, peel, scrape


@dataclass(frozen=True)
class Task:
    category: str  # physics.tools.CATEGORIES
    config: type  # the task's constants (config_from fills it from policy.<task>)
    draw_trial: Callable[..., Any]
    run_trial: Callable[..., Any]


TASKS: dict[str, Task] = {
    "scrape": Task("scraper", scrape.ScrapeConfig, scrape.draw_trial, scrape.run_trial),
    "draw": Task("crayon", draw.DrawConfig, draw.draw_trial, draw.run_trial),
    "peel": Task("peeler", peel.PeelConfig, peel.draw_trial, peel.run_trial),
}
