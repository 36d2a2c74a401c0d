"""Stage `tactile`: the sensor response (base model, effects, filters) to the simulated pad loads."""

from __future__ import annotations

from collections.abc import Iterator

from physics.pads import PadModel
from physics.sensor import FilterConfig, respond_with_wrench
from physics.sensor_state import LOAD_FIELDS, SensorState
from pipeline.context import StageContext
from pipeline.runtime import iter_items
from schemas.base import config_from
from schemas.dynamics import PAD_FIELDS
from schemas.params import SensorParams
from schemas.tactile import CHANNELS
from stages.common import episode_slices
from stages.sensor_setup import resolve_effects


def run(ctx: StageContext) -> None:
    s = ctx.section_as(SensorParams)
    effects = resolve_effects(s, ctx.params_path)
    filters = config_from(FilterConfig, s.filters)
    dyn = ctx.read("dynamics")
    pads, off = dyn.numpy("pad"), dyn.numpy("frame_offsets")
    rows = {n: dyn.reader(n) for n in ("t", "session_time", *LOAD_FIELDS)}

    def states() -> Iterator[SensorState]:  # built as the window frees up: only a few episodes held at once
        for e, frames in episode_slices(dyn):
            lo, hi = frames.start, frames.stop
            yield SensorState.of_episode(
                rows["t"].read(lo, hi),
                rows["session_time"].read(lo, hi),
                {n: rows[n].read(lo, hi) for n in LOAD_FIELDS},
                PadModel(**dict(zip(PAD_FIELDS, pads[e], strict=True))),
                ctx.rng(e),
            )

    w = ctx.writer("tactile")
    markers, wrench = w.appender("markers", int(off[-1])), w.appender("wrench_tac", int(off[-1]))
    for m, wr in iter_items(
        respond_with_wrench, states(), label="tactile", total=len(off) - 1, effects=effects, filters=filters
    ):
        markers.append(m)
        wrench.append(wr)
    w.set_attrs(channels=list(CHANNELS), effects=[e.model_dump(mode="json") for e in s.effects])
