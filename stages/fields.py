"""Stage `fields`: the SCField export, one model's contact field (probability, calibrated decision, force) on
every frame and tool point of the first `fields.sim_episodes` sim test-split episodes and of every measured
episode, with the tool points in the world and the tool frame and the semantic field's part probabilities.
docs/fields-format.md is the format; learning/fields.py the arrays; learning/predict.py the inference."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from learning.fields import field_arrays, predict_field
from learning.predict import MEASURED_KEYS, Model, PredictError, check_recording_shapes, load_model, recording_inputs
from learning.samples import FrameInputs
from learning.train import torch_threads
from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.runtime import progress_bar
from stages.datasets import Source, sim_source, splits
from schemas.params import FieldsParams

#: the stage's random streams (ctx.rng(name)): the environment points of the sim frames, of the measured frames
RNG_STREAMS = {"sim": 0, "measured": 1}


def run(ctx: StageContext) -> None:
    with torch_threads(ctx.section_as(FieldsParams).threads):
        _run(ctx)


def _model(ctx: StageContext) -> Model:
    variant = ctx.section_as(FieldsParams).variant
    try:
        return load_model(ctx.read_variant_dir("model", variant))
    except PredictError as exc:
        raise UserError(f"fields: models/{variant}: {exc}") from None


def _parts(ctx: StageContext, key: str, points: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """The semantic field's part probabilities of the side's tools, which must be the side's tool points."""
    parts = ctx.read("semantic_parts")
    prob = parts.numpy(key)
    if prob.shape[:2] != points.shape[:2]:
        raise UserError(f"fields: semantic_parts.{key}: expected shape {points.shape[:2]} (tools, points) as the "
                        f"source's tool points, found {prob.shape[:2]}")
    return prob, list(parts.attrs["part_names"])


def _export(ctx: StageContext, key: str, side: str, model: Model, inputs: Iterable[FrameInputs], n: int,
            arrays: dict[str, np.ndarray], part_names: list[str]) -> None:
    t = ctx.params.train
    with progress_bar() as bar:
        task = bar.add_task(f"fields {side}", total=n)
        try:
            prob, force, contact = predict_field(model, inputs, ctx.rng(side), env_points=t.env_points,
                                                 env_radius=t.env_radius, batch=ctx.section_as(FieldsParams).batch,
                                                 advance=lambda k: bar.advance(task, k))
        except PredictError as exc:
            raise UserError(f"fields: {side}: {exc}") from None
    w = ctx.writer(key)
    for name, values in {**arrays, "contact_prob": prob, "contact": contact, "force": force}.items():
        w.write(name, values)
    w.set_attrs(part_names=part_names, variant=model.variant.name, threshold=model.threshold,
                calibrated=model.calibrated, source=side)


def strided(frames: np.ndarray, episode: np.ndarray, offsets: np.ndarray, stride: int) -> np.ndarray:
    """The frames whose place in their episode is a multiple of stride (each episode's first kept)."""
    return frames[(frames - offsets[episode[frames]]) % stride == 0]


def _lazy_inputs(src: Source, frames: np.ndarray, size: int = 256) -> Iterator[FrameInputs]:
    """src.inputs of sorted frames, a chunk at a time: a long export never holds every frame's inputs."""
    for lo in range(0, len(frames), size):
        yield from src.inputs(frames[lo : lo + size])


def _run(ctx: StageContext) -> None:
    model = _model(ctx)
    sim = sim_source(ctx)
    episodes = np.sort(splits(ctx, sim)["test"])[: ctx.section_as(FieldsParams).sim_episodes]
    frames = strided(sim.frames_of(episodes), sim.episode, sim.offsets, ctx.section_as(FieldsParams).frame_stride)
    prob, names = _parts(ctx, "sim_prob", sim.points_tool)
    t = ctx.read("dynamics").numpy("t")
    arrays = field_arrays(frames, sim.episode, sim.offsets, t, sim.tool, sim.tool_pose, sim.points_tool, prob)
    _export(ctx, "fields_sim", "sim", model, _lazy_inputs(sim, frames), len(frames), arrays, names)

    m = ctx.read("measured")
    measured = {k: m.numpy(k) for k in (*MEASURED_KEYS, "t")}
    try:
        check_recording_shapes(model, measured)
    except PredictError as exc:
        raise UserError(f"fields: {exc}") from None
    prob, names = _parts(ctx, "measured_prob", measured["tool_points"])
    frames = strided(np.arange(len(measured["episode"]), dtype=np.int64), measured["episode"],
                     measured["frame_offsets"], ctx.section_as(FieldsParams).frame_stride)
    arrays = field_arrays(frames, measured["episode"], measured["frame_offsets"], measured["t"], measured["tool"],
                          measured["tool_pose"], measured["tool_points"], prob)
    scale = float(ctx.read_json("calibration")["scale"])
    _export(ctx, "fields_measured", "measured", model, recording_inputs(measured, scale, frames), len(frames), arrays,
            names)
