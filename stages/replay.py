"""Stage `replay`: every measured episode through the model's own pads and sensor (docs/design.md 8.1)."""

from __future__ import annotations

import numpy as np

from physics.pseudo_labels import contact_signal, noise_thresholds
from physics.replay import compose, in_hand_delta, in_hand_drift, phases_from_signal, remove_drift, rest_deformation
from physics.scene import middle_pad
from physics.sensor import respond_with_wrench
from physics.sensor_state import SensorState, deformation_loads
from pipeline.context import StageContext
from pipeline.errors import warn
from pipeline.runtime import map_items
from schemas.dynamics import PAD_FIELDS
from schemas.params import ReplayParams
from stages.common import episode_slices, scene_config
from stages.sensor_setup import replay_filters, resolve_effects


def run(ctx: StageContext) -> None:
    p = ctx.section_as(ReplayParams)
    m = ctx.read("measured")
    effects = resolve_effects(ctx.params.sensor, ctx.params_path)
    filters = replay_filters(ctx.params.sensor, p)
    markers = m.numpy("markers")
    signal = contact_signal(markers, m.numpy("episode"))
    ids, thresholds = noise_thresholds(signal, m.numpy("episode"), p.noise_frames, p.noise_k)
    threshold = dict(zip(ids.tolist(), thresholds.tolist(), strict=True))  # by episode id: empty ones have none
    ranges = scene_config(ctx.params.scene).ranges  # the model's own pads: the middle of its scene's ranges
    states, deltas, pads, empty, slices, phases = [], [], [], [], [], []
    for e, frames in episode_slices(m):
        pad = middle_pad(ranges, float(m.numpy("grasp_half_gap")[e]))
        pads.append(pad)
        if frames.stop == frames.start:  # legal in a recording, nothing to replay: its pads still line up by episode
            empty.append(e)
            continue
        motion = in_hand_delta(m.numpy("hand_pose")[frames], m.numpy("tool_pose")[frames], p.rest_frames)
        deltas.append(compose(motion, rest_deformation(markers[frames][: p.rest_frames].mean(axis=0), pad)))
        slices.append((e, frames))
        phases.append(phases_from_signal(signal[frames] > threshold[e]))
    t_all = m.numpy("t")

    def states_of(deltas: list[np.ndarray]) -> list[SensorState]:
        out = []
        for (e, frames), delta, phase in zip(slices, deltas, phases, strict=True):
            t = t_all[frames]
            delta_dot = np.gradient(delta, t, axis=0) if len(t) > 1 else np.zeros_like(delta)
            out.append(
                SensorState.of_episode(
                    t - t[0], t, deformation_loads(pads[e], delta, delta_dot, phase), pads[e], ctx.rng(e)
                )
            )
        return out

    states = states_of(deltas)
    results = map_items(respond_with_wrench, states, label="replay", effects=effects, filters=filters)
    rates = np.zeros((len(deltas), 6))
    if p.in_hand_drift:  # the recorded pose's drift, fitted to the markers and taken out (first order)
        for k, ((e, frames), (replayed, _)) in enumerate(zip(slices, results, strict=True)):
            rates[k] = in_hand_drift(t_all[frames], markers[frames], replayed, pads[e], p.rest_frames)
        deltas = [
            remove_drift(d, t_all[f], r, p.rest_frames) for d, (_, f), r in zip(deltas, slices, rates, strict=True)
        ]
        states = states_of(deltas)
        results = map_items(
            respond_with_wrench, states, label="replay (drift removed)", effects=effects, filters=filters
        )
    w = ctx.writer("replay")
    w.write("markers", np.concatenate([r[0] for r in results]))
    w.write("wrench_tac", np.concatenate([r[1] for r in results]))
    w.write("delta", np.concatenate(deltas))
    if p.in_hand_drift:
        w.write("drift_rate", rates)
    for name in ("pressure", "traction", "slip_velocity", "phase"):
        w.write(name, np.concatenate([getattr(s, name) for s in states]))
    if empty:
        warn(f"replay: skipped {len(empty)} empty episode(s) of the recording: {empty[:10]}")
        ctx.note("empty_episodes", empty)
    w.set_attrs(
        pad_fields=list(PAD_FIELDS),
        pads=[[getattr(pad, f) for f in PAD_FIELDS] for pad in pads],
        effects=[e.model_dump(mode="json") for e in ctx.params.sensor.effects],
    )
