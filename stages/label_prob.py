"""Stage `label-prob`: SDF contact probability of every tool point in every frame."""

from __future__ import annotations

import numpy as np

from physics.force_labels import EpisodeContacts, touch_gated
from physics.labels import EpisodeGeometry, episode_probabilities
from pipeline.context import StageContext
from pipeline.runtime import iter_items
from schemas.params import LabelProbParams
from stages.common import ContactReader, episode_slices


def run(ctx: StageContext) -> None:
    p = ctx.section_as(LabelProbParams)
    tools, dyn = ctx.read("tools"), ctx.read("dynamics")
    points, env, ep_tool = tools.numpy("points"), dyn.numpy("environment"), dyn.numpy("episode_tool")
    poses, n = dyn.reader("tool_pose"), int(dyn.numpy("frame_offsets")[-1])
    geos = (  # lazily, episode by episode: a few in flight, never the whole run's poses
        EpisodeGeometry(points[ep_tool[e]].astype(np.float64), poses.read(frames.start, frames.stop), env[e])
        for e, frames in episode_slices(dyn)
    )
    w = ctx.writer("label_prob")
    prob, sdf = w.appender("prob", n), w.appender("sdf", n)
    contacts, slices = ContactReader(dyn), episode_slices(dyn)
    for pr, sd in iter_items(
        episode_probabilities,
        geos,
        label="label-prob",
        total=len(env),
        k=p.k,
        half_gap=p.half_gap,
        frames_per_call=p.frames_per_call,
    ):
        _, frames = next(slices)
        prob.append(touch_gated(pr, EpisodeContacts(**contacts.read(frames))) if p.touch_gate else pr)
        sdf.append(sd)
