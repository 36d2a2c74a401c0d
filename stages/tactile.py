"""Stage `tactile`: the sensor response (base model, effects, filters) to the simulated pad loads."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from physics.pads import PadModel
from physics.sensor import FilterConfig, SensorState, respond, tactile_wrench
from pipeline.context import StageContext
from pipeline.runtime import iter_items
from schemas.dynamics import PAD_FIELDS
from schemas.tactile import CHANNELS
from stages.common import episode_slices
from stages.sensor_setup import resolve_effects


def run(ctx: StageContext) -> None:
    s = ctx.section
    effects = resolve_effects(ctx)
    filters = FilterConfig(**s.filters.model_dump())
    dyn = ctx.read("dynamics")
    pads, off = dyn.numpy("pad"), dyn.numpy("frame_offsets")
    rows = {n: dyn.reader(n) for n in ("t", "session_time", "pressure", "traction", "slip_velocity", "phase")}

    def states() -> Iterator[SensorState]:  # built as the window frees up: only a few episodes held at once
        for e, frames in episode_slices(dyn):
            lo, hi = frames.start, frames.stop
            yield SensorState(
                t=rows["t"].read(lo, hi),
                session_time=rows["session_time"].read(lo, hi),
                pressure=rows["pressure"].read(lo, hi),
                traction=rows["traction"].read(lo, hi),
                slip_velocity=rows["slip_velocity"].read(lo, hi),
                phase=rows["phase"].read(lo, hi),
                pad=PadModel(**dict(zip(PAD_FIELDS, pads[e], strict=True))),
                rng=ctx.rng(e),
            )

    w = ctx.writer("tactile")
    markers, wrench = w.appender("markers", int(off[-1])), w.appender("wrench_tac", int(off[-1]))
    for m, wr in iter_items(_respond, states(), label="tactile", total=len(off) - 1, effects=effects, filters=filters):
        markers.append(m)
        wrench.append(wr)
    w.set_attrs(channels=list(CHANNELS), effects=[e.model_dump(mode="json") for e in s.effects])


def _respond(state: SensorState, effects: list, filters: FilterConfig) -> tuple[np.ndarray, np.ndarray]:
    markers = respond(state, effects, filters)
    return markers, tactile_wrench(markers, state.pad)
