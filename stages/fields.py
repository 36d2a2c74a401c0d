"""Stage `fields`: the SCField export, one model's contact field (probability, calibrated decision, force) on
every frame and tool point of the first `fields.sim_episodes` sim test-split episodes and of every measured
episode, with the tool points in the world and the tool frame and the semantic field's part probabilities.
docs/fields-format.md is the format; learning/fields.py the arrays; learning/predict.py the inference."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from learning.fields import field_arrays, predict_field
from learning.predict import MEASURED_KEYS, Model, PredictError, check_recording_shapes, load_model, recording_inputs
from learning.samples import FrameInputs
from learning.train import torch_threads
from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.runtime import progress_bar
from pipeline.store import Artifact, ArtifactWriter
from schemas.params import FieldsParams, TrainParams
from stages.datasets import SIM_INPUTS, Source, check_model_calibration, marker_calibration, sim_source, splits

#: the stage's random streams (ctx.rng(name)): the environment points of the sim frames, of the measured frames
RNG_STREAMS = {"sim": 0, "measured": 1}


def run(ctx: StageContext) -> None:
    p = ctx.section_as(FieldsParams)
    with torch_threads(p.threads):
        model = _model(ctx.read_variant_dir("model", p.variant), p.variant)
        sim = sim_source(*map(ctx.read, SIM_INPUTS))
        episodes = np.sort(splits(sim, ctx.params)["test"])[: p.sim_episodes]
        frames = strided(sim.frames_of(episodes), sim.episode, sim.offsets, p.frame_stride)
        prob, names = _parts(ctx.read("semantic_parts"), "sim_prob", sim.points_tool)
        t = ctx.read("dynamics").numpy("t")
        arrays = field_arrays(frames, sim.episode, sim.offsets, t, sim.tool, sim.tool_pose, sim.points_tool, prob)
        field = _field("sim", model, _lazy_inputs(sim, frames), len(frames), ctx.rng("sim"), ctx.params.train, p)
        _write(ctx.writer("fields_sim"), "sim", model, arrays, field, names)

        m = ctx.read("measured")
        measured = {k: m.numpy(k) for k in (*MEASURED_KEYS, "t")}
        try:
            check_recording_shapes(model, measured)
        except PredictError as exc:
            raise UserError(f"fields: {exc}") from None
        prob, names = _parts(ctx.read("semantic_parts"), "measured_prob", measured["tool_points"])
        frames = strided(
            np.arange(len(measured["episode"]), dtype=np.int64),
            measured["episode"],
            measured["frame_offsets"],
            p.frame_stride,
        )
        arrays = field_arrays(
            frames,
            measured["episode"],
            measured["frame_offsets"],
            measured["t"],
            measured["tool"],
            measured["tool_pose"],
            measured["tool_points"],
            prob,
        )
        markers = marker_calibration(ctx.read_json("calibration"), ctx.params.train)
        check_model_calibration(model.config, markers, f"fields: models/{p.variant}")
        field = _field(
            "measured",
            model,
            recording_inputs(measured, markers, frames),
            len(frames),
            ctx.rng("measured"),
            ctx.params.train,
            p,
        )
        _write(ctx.writer("fields_measured"), "measured", model, arrays, field, names)


def _model(model_dir: Path, variant: str) -> Model:
    try:
        return load_model(model_dir)
    except PredictError as exc:
        raise UserError(f"fields: models/{variant}: {exc}") from None


def _parts(parts: Artifact, key: str, points: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """The semantic field's part probabilities of the side's tools, which must be the side's tool points."""
    prob = parts.numpy(key)
    if prob.shape[:2] != points.shape[:2]:
        raise UserError(
            f"fields: semantic_parts.{key}: expected shape {points.shape[:2]} (tools, points) as the "
            f"source's tool points, found {prob.shape[:2]}"
        )
    return prob, list(parts.attrs["part_names"])


def _field(
    side: str,
    model: Model,
    inputs: Iterable[FrameInputs],
    n: int,
    rng: np.random.Generator,
    train: TrainParams,
    p: FieldsParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(prob, force, contact) of the model on the side's n frames, their environment points drawn from rng."""
    with progress_bar() as bar:
        task = bar.add_task(f"fields {side}", total=n)
        try:
            return predict_field(
                model,
                inputs,
                rng,
                env_points=train.env_points,
                env_radius=train.env_radius,
                batch=p.batch,
                advance=lambda k: bar.advance(task, k),
            )
        except PredictError as exc:
            raise UserError(f"fields: {side}: {exc}") from None


def _write(
    w: ArtifactWriter,
    side: str,
    model: Model,
    arrays: dict[str, np.ndarray],
    field: tuple[np.ndarray, np.ndarray, np.ndarray],
    part_names: list[str],
) -> None:
    prob, force, contact = field
    for name, values in {**arrays, "contact_prob": prob, "contact": contact, "force": force}.items():
        w.write(name, values)
    w.set_attrs(
        part_names=part_names,
        variant=model.variant.name,
        threshold=model.threshold,
        calibrated=model.calibrated,
        source=side,
    )


def strided(frames: np.ndarray, episode: np.ndarray, offsets: np.ndarray, stride: int) -> np.ndarray:
    """The frames whose place in their episode is a multiple of stride (each episode's first kept)."""
    return frames[(frames - offsets[episode[frames]]) % stride == 0]


def _lazy_inputs(src: Source, frames: np.ndarray, size: int = 256) -> Iterator[FrameInputs]:
    """src.inputs of sorted frames, a chunk at a time: a long export never holds every frame's inputs."""
    for lo in range(0, len(frames), size):
        yield from src.inputs(frames[lo : lo + size])
