"""Stage `label-force`: contact forces extrapolated from the manifold onto every tool point."""

from __future__ import annotations

import numpy as np

from physics.labels import EpisodeContacts, EpisodeGeometry, episode_forces
from pipeline.context import StageContext
from pipeline.runtime import map_items
from stages.common import episode_contacts, episode_slices


def run(ctx: StageContext) -> None:
    p = ctx.section
    tools, dyn = ctx.read("tools"), ctx.read("dynamics")
    points, env, ep_tool = tools.numpy("points"), dyn.numpy("environment"), dyn.numpy("episode_tool")
    items = [
        (
            EpisodeGeometry(points[ep_tool[e]].astype(np.float64), dyn.numpy("tool_pose")[frames], env[e]),
            EpisodeContacts(**episode_contacts(dyn, frames)),
        )
        for e, frames in episode_slices(dyn)
    ]
    results = map_items(
        _label, items, label="label-force",
        lambda_dist=p.lambda_dist, d_thresh=p.d_thresh, percentile=p.percentile, frames_per_call=p.frames_per_call,
    )
    w = ctx.writer("label_force")
    w.write("force", np.concatenate([r[0] for r in results]))
    w.write("manifold_normal_total", np.concatenate([r[1] for r in results]))
    w.write("label_normal_total", np.concatenate([r[2] for r in results]))


def _label(item: tuple[EpisodeGeometry, EpisodeContacts], **kwargs: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return episode_forces(*item, **kwargs)
