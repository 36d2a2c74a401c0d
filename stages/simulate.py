"""Stage `simulate`: pybullet episodes for every tool → artifacts/sim/dynamics.zarr."""

from __future__ import annotations

import numpy as np

from physics.environment import VECTOR_FIELDS, draw_environment
from physics.scene import EpisodeRecord, EpisodeSpec, SceneConfig, draw_episode
from physics.tools import ToolGeometry
from pipeline.context import StageContext
from pipeline.runtime import map_items
from schemas.dynamics import PAD_FIELDS, PHASES, TASKS
from stages.common import concat_offsets, scene_config, session_times, simulate, tool_geometry

def plan_episodes(ctx: StageContext, tools: list[ToolGeometry], cfg: SceneConfig) -> list[tuple[int, EpisodeSpec]]:
    """(tool index, spec) of every episode; episode e draws everything from its own generator."""
    per_tool = ctx.params.episodes.per_tool
    plan = []
    for i, tool in enumerate(tools):
        for k in range(per_tool):
            rng = ctx.rng(i * per_tool + k)
            env = draw_environment(tool.category, ctx.params.episodes.table_heights, rng)
            plan.append((i, draw_episode(tool.category, tool, env, rng, cfg)))
    return plan


def write_dynamics(ctx: StageContext, key: str, plan: list[tuple[int, EpisodeSpec]], records: list[EpisodeRecord],
                   record_hz: float) -> None:
    """Concatenate episode records into the dynamics schema (also used by the measurement worlds)."""
    w = ctx.writer(key)
    frames = [r.n_frames for r in records]
    for name in EpisodeRecord.FRAME_FIELDS:
        w.write(name, np.concatenate([getattr(r, name) for r in records]))
    w.write("session_time", np.concatenate(session_times(records, record_hz)))
    w.write("episode", np.repeat(np.arange(len(records)), frames))
    w.write("tool", np.repeat([i for i, _ in plan], frames))
    w.write("contact_offsets", concat_offsets([r.contact_offsets for r in records]))
    for name in EpisodeRecord.CONTACT_FIELDS:
        w.write(name, np.concatenate([getattr(r, name) for r in records]))
    w.write("frame_offsets", np.concatenate([[0], np.cumsum(frames)]))
    w.write("episode_tool", np.array([i for i, _ in plan]))
    w.write("episode_task", np.array([TASKS.index(s.task) for _, s in plan]))
    w.write("table_z", np.array([s.environment.table_z for _, s in plan]))
    w.write("environment", np.stack([s.environment.to_vector() for _, s in plan]))
    w.write("pad", np.array([[getattr(r.pad, f) for f in PAD_FIELDS] for r in records]))
    w.write("gains", np.array([[s.kp_trans, s.kp_rot] for _, s in plan]))
    w.set_attrs(phase_names=list(PHASES), task_names=list(TASKS), environment_fields=list(VECTOR_FIELDS),
                pad_fields=list(PAD_FIELDS), record_hz=record_hz)


def run(ctx: StageContext) -> None:
    cfg = scene_config(ctx.params.scene)
    art = ctx.read("tools")
    tools = [tool_geometry(art, i) for i in range(len(art.numpy("category")))]
    plan = plan_episodes(ctx, tools, cfg)
    records = map_items(simulate, [(tools[i], spec) for i, spec in plan], label="simulate", cfg=cfg)
    write_dynamics(ctx, "dynamics", plan, records, cfg.record_hz)
