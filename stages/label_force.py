"""Stage `label-force`: contact forces extrapolated from the manifold onto every tool point.

The signed distance of every point in every frame is read from label-prob's `sdf` (the same Open3D call on the
same points), not recomputed: that was most of this stage's time (bench/README.md, docs/decisions.md #13).
"""

from __future__ import annotations

import numpy as np

from physics.force_labels import EpisodeContacts, episode_forces
from physics.labels import EpisodeGeometry
from pipeline.context import StageContext
from pipeline.runtime import iter_items
from schemas.params import LabelForceParams
from stages.common import ContactReader, episode_slices


def run(ctx: StageContext) -> None:
    p = ctx.section_as(LabelForceParams)
    tools, dyn, prob = ctx.read("tools"), ctx.read("dynamics"), ctx.read("label_prob")
    points, env, ep_tool = tools.numpy("points"), dyn.numpy("environment"), dyn.numpy("episode_tool")
    poses, n = dyn.reader("tool_pose"), int(dyn.numpy("frame_offsets")[-1])
    sdf = prob.reader("sdf")
    contacts = ContactReader(dyn)
    items = (  # lazily, episode by episode
        (
            EpisodeGeometry(points[ep_tool[e]].astype(np.float64), poses.read(frames.start, frames.stop), env[e]),
            EpisodeContacts(**contacts.read(frames)),
            sdf.read(frames.start, frames.stop).astype(np.float64),  # float32 on disk: exact, as episode_sdf made it
        )
        for e, frames in episode_slices(dyn)
    )
    w = ctx.writer("label_force")
    force, manifold, label = (w.appender(k, n) for k in ("force", "manifold_normal_total", "label_normal_total"))
    for f, m, lt in iter_items(
        _label,
        items,
        label="label-force",
        total=len(env),
        lambda_dist=p.lambda_dist,
        d_thresh=p.d_thresh,
        percentile=p.percentile,
    ):
        force.append(f)
        manifold.append(m)
        label.append(lt)


def _label(
    item: tuple[EpisodeGeometry, EpisodeContacts, np.ndarray], **kwargs: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    geo, contacts, sdf = item
    return episode_forces(geo, contacts, sdf=sdf, **kwargs)
