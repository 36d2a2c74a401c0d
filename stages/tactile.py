"""Stage `tactile`: the sensor response (base model, effects, filters) to the simulated pad loads."""

from __future__ import annotations

import numpy as np

from physics.pads import PadModel
from physics.sensor import FilterConfig, SensorState, respond, tactile_wrench
from pipeline.context import StageContext
from pipeline.runtime import map_items
from schemas.dynamics import PAD_FIELDS
from schemas.tactile import CHANNELS
from stages.common import episode_slices
from stages.sensor_setup import resolve_effects


def run(ctx: StageContext) -> None:
    s = ctx.section
    effects = resolve_effects(ctx)
    filters = FilterConfig(**s.filters.model_dump())
    dyn = ctx.read("dynamics")
    pads = dyn.numpy("pad")
    states = [
        SensorState(
            t=dyn.numpy("t")[frames],
            session_time=dyn.numpy("session_time")[frames],
            pressure=dyn.numpy("pressure")[frames],
            traction=dyn.numpy("traction")[frames],
            slip_velocity=dyn.numpy("slip_velocity")[frames],
            phase=dyn.numpy("phase")[frames],
            pad=PadModel(**dict(zip(PAD_FIELDS, pads[e], strict=True))),
            rng=ctx.rng(e),
        )
        for e, frames in episode_slices(dyn)
    ]
    results = map_items(_respond, states, label="tactile", effects=effects, filters=filters)
    w = ctx.writer("tactile")
    w.write("markers", np.concatenate([r[0] for r in results]))
    w.write("wrench_tac", np.concatenate([r[1] for r in results]))
    w.set_attrs(channels=list(CHANNELS), effects=[e.model_dump(mode="json") for e in s.effects])


def _respond(state: SensorState, effects: list, filters: FilterConfig) -> tuple[np.ndarray, np.ndarray]:
    markers = respond(state, effects, filters)
    return markers, tactile_wrench(markers, state.pad)
