"""Stage `label-prob`: SDF contact probability of every tool point in every frame."""

from __future__ import annotations

import numpy as np

from physics.labels import EpisodeGeometry, episode_probabilities
from pipeline.context import StageContext
from pipeline.runtime import map_items
from stages.common import episode_slices


def run(ctx: StageContext) -> None:
    p = ctx.section
    tools, dyn = ctx.read("tools"), ctx.read("dynamics")
    points, env, ep_tool = tools.numpy("points"), dyn.numpy("environment"), dyn.numpy("episode_tool")
    geos = [
        EpisodeGeometry(points[ep_tool[e]].astype(np.float64), dyn.numpy("tool_pose")[frames], env[e])
        for e, frames in episode_slices(dyn)
    ]
    results = map_items(
        episode_probabilities, geos, label="label-prob", k=p.k, half_gap=p.half_gap, frames_per_call=p.frames_per_call
    )
    w = ctx.writer("label_prob")
    w.write("prob", np.concatenate([r[0] for r in results]))
    w.write("sdf", np.concatenate([r[1] for r in results]))
