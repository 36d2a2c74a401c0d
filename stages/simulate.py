"""Stage `simulate`: pybullet episodes for every tool → artifacts/sim/dynamics.zarr."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from physics.environment import VECTOR_FIELDS
from physics.episode_plan import hovering_scrapers, plan_episodes
from physics.plausibility import Verdict, assess
from physics.scene import EpisodeRecord, EpisodeSpec
from physics.session import session_clock
from pipeline.context import StageContext
from pipeline.runtime import iter_items
from pipeline.store import ArtifactWriter
from schemas.dynamics import IMPLAUSIBLE_REASONS, PAD_FIELDS, PHASES, TASKS
from schemas.params import SceneParams
from stages.common import scene_config, simulate_item
from stages.tools_codec import tool_geometry

#: per-episode streams are ctx.rng(e); the hover clearance of episode e is item e of its own stream
RNG_STREAMS = {"hover": 1_000_000}


def write_dynamics(
    w: ArtifactWriter, plan: list[tuple[int, EpisodeSpec]], records: Iterable[EpisodeRecord], record_hz: float
) -> list[Verdict]:
    """Episode records, in plan order, into the dynamics schema as they arrive: each episode's rows are appended
    and dropped, so memory holds a chunk per array, not the run (same bytes as concatenating them all).
    Returns each episode's plausibility, also written per episode (physics.plausibility)."""
    # lengths are only known once simulated (contacts), so rows are spooled and laid out at the end
    frame = {n: w.appender(n) for n in (*EpisodeRecord.FRAME_FIELDS, "session_time", "episode", "tool")}
    contact = {n: w.appender(n) for n in EpisodeRecord.CONTACT_FIELDS}
    contact_offsets = w.appender("contact_offsets")
    contact_offsets.append(np.zeros(1, dtype=np.int64))
    frames, pads, contact_base, verdicts = [0], [], 0, []
    for e, ((i, _), (r, session_t)) in enumerate(zip(plan, session_clock(records, record_hz), strict=True)):
        for name in EpisodeRecord.FRAME_FIELDS:
            frame[name].append(getattr(r, name))
        frame["session_time"].append(session_t)
        frame["episode"].append(np.full(r.n_frames, e))
        frame["tool"].append(np.full(r.n_frames, i))
        contact_offsets.append(np.asarray(r.contact_offsets[1:], dtype=np.int64) + contact_base)  # concat_offsets
        contact_base += int(r.contact_offsets[-1])
        for name in EpisodeRecord.CONTACT_FIELDS:
            contact[name].append(getattr(r, name))
        frames.append(frames[-1] + r.n_frames)
        pads.append([getattr(r.pad, f) for f in PAD_FIELDS])
        verdicts.append(assess(r.wrench, r.delta, r.pad))
    w.write("frame_offsets", np.array(frames))
    w.write("episode_tool", np.array([i for i, _ in plan]))
    w.write("episode_task", np.array([TASKS.index(s.task) for _, s in plan]))
    w.write("table_z", np.array([s.environment.table_z for _, s in plan]))
    w.write("environment", np.stack([s.environment.to_vector() for _, s in plan]))
    w.write("pad", np.array(pads))
    w.write("gains", np.array([[s.kp_trans, s.kp_rot] for _, s in plan]))
    w.write("implausible", np.array([v.implausible for v in verdicts], dtype=bool))
    w.write("implausible_reason", np.array([v.code for v in verdicts], dtype=np.int8))
    w.write("grip_utilization", np.array([v.grip_utilization for v in verdicts]))
    w.write("pad_disagreement", np.array([v.disagreement for v in verdicts]))
    w.set_attrs(
        phase_names=list(PHASES),
        task_names=list(TASKS),
        environment_fields=list(VECTOR_FIELDS),
        pad_fields=list(PAD_FIELDS),
        record_hz=record_hz,
        implausible_reasons=list(IMPLAUSIBLE_REASONS),
    )
    return verdicts


def run(ctx: StageContext) -> None:
    cfg = scene_config(ctx.section_as(SceneParams))
    episodes = ctx.params.episodes
    art = ctx.read("tools")
    tools = [tool_geometry(art, i) for i in range(len(art.numpy("category")))]
    rngs = [ctx.rng(e) for e in range(len(tools) * episodes.per_tool)]  # episode e's own stream
    plan = plan_episodes(tools, cfg, episodes.table_heights, episodes.per_tool, rngs)
    if episodes.scraper_hover is not None:  # each hover from a stream of its own: every other draw keeps its bytes
        plan = hovering_scrapers(plan, tools, episodes.scraper_hover, [ctx.rng("hover", e) for e in range(len(plan))])
    items = ((tools[i], spec) for i, spec in plan)
    records = iter_items(simulate_item, items, label="simulate", total=len(plan), cfg=cfg)
    verdicts = write_dynamics(ctx.writer("dynamics"), plan, records, cfg.record_hz)
    flagged = {str(e): list(v.reasons) for e, v in enumerate(verdicts) if v.implausible}
    if flagged:  # a provenance note only when there is one: a clean run's attributes stay as they were
        ctx.note("implausible_episodes", flagged)
        print(f"simulate: {len(flagged)} of {len(verdicts)} episodes implausible, left out of training: {flagged}")
