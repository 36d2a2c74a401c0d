"""Inference for users: a trained model directory run on frames of a recording, in memory (no I/O of the engine's).

`load_model(dir)` reads `weights.pt` (weights only: no pickled code runs) and the `config.json` beside it
(learning/model_dir.py), and refuses a directory of another layout with one `PredictError` naming the key, the
expected and the found value.
`recording_inputs` turns frames of a recording in the measurement format (docs/measurement-format.md) into the
`FrameInputs` the evaluate stage builds from the same arrays (stages/datasets.py `Source.inputs` with
`real_source`'s calibration and environment); `predict` composes their clouds exactly as evaluate's `_predict`
does, so the same frames, generator and batch size give the same bytes (tests/commands/test_predict.py).
docs/predict.md is the user's guide.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from learning.clouds import Augment, index_samples, iterate_batches
from learning.ensemble import ContactFieldEnsemble
from learning.ensemble import network as build_network
from learning.metrics import THRESHOLD
from learning.model_dir import CONFIG, WEIGHTS, ModelConfig, ModelDirError, load_weights
from learning.pointnet2 import ContactFieldNet, NetConfig
from learning.samples import FrameInputs, compose_sample, frame_inputs
from learning.train import predict_batches
from learning.variants import Variant
from physics.calibration import MarkerCalibration
from physics.environment import Environment
from physics.labels import place_points_per_frame

#: the evaluate stage's random streams (its RNG_STREAMS; ctx.rng(name, i): item index + i of the stage's generators,
#: the indices these draws always had): the environment points of every cloud, each split's frames (i: its place
#: in SPLITS), its bootstrap. Here because `scf predict` draws its clouds from the same `clouds` stream.
EVALUATE_STREAMS = {"clouds": 7, "split-frames": 100, "bootstrap": 200, "orderings": 300}
#: the measured arrays a prediction reads (docs/measurement-format.md)
MEASURED_KEYS = (
    "episode",
    "frame_offsets",
    "tool",
    "tool_pose",
    "hand_pose",
    "markers",
    "table_z",
    "grasp_half_gap",
    "tool_points",
)


class PredictError(ValueError):
    """A model directory or input arrays the model cannot be run on; the message names field, expected, found."""


@dataclass(frozen=True, eq=False)
class Model:
    """A trained model ready for inference (eval mode, on the CPU until `predict` moves it)."""

    path: Path
    variant: Variant
    net: NetConfig
    network: ContactFieldNet | ContactFieldEnsemble
    threshold: float | None  # the decision threshold (0.5 where the calibrated one is folded in); None: no prob head
    calibrated: bool  # False: config.json had no threshold, the paper's 0.5 stands in
    config: ModelConfig  # config.json as written by the train stage


@dataclass(frozen=True)
class Prediction:
    """Per frame and tool point: prob (F, P) in [0, 1], force (F, P, 3) in N (world frame), decisions (F, P)
    bool at the model's calibrated threshold and at the paper's 0.5."""

    prob: np.ndarray
    force: np.ndarray
    decision: np.ndarray
    decision_05: np.ndarray


def load_model(path: str | Path) -> Model:
    """The model in a directory written by `train@<variant>` (weights.pt + config.json, learning/model_dir.py)."""
    path = Path(path)
    for p in (path / CONFIG, path / WEIGHTS):
        if not p.is_file():
            raise PredictError(f"--model: {p.name}: expected a file in the model directory {path}, found none")
    try:
        config = ModelConfig.read(path)
    except ModelDirError as exc:
        raise PredictError(str(exc)) from None
    network = build_network(config.net, config.members)
    try:
        state = load_weights(path)
    except Exception as exc:  # noqa: BLE001 - a pickle with code (refused by weights_only), a truncated file
        raise PredictError(
            f"weights.pt: expected a weights-only state_dict, found {type(exc).__name__}: "
            f"{' '.join(str(exc).split())[:200]}"
        ) from None
    try:
        network.load_state_dict(state)
    except (RuntimeError, AttributeError, TypeError) as exc:
        raise PredictError(
            f"weights.pt: expected the parameters of the {config.variant.name!r} network config.json "
            f"describes, found {' '.join(str(exc).split())[:300]}"
        ) from None
    network.eval()
    threshold, calibrated = config.decision_threshold
    return Model(path, config.variant, config.net, network, threshold, calibrated, config)


def check_recording_shapes(model: Model, measured: Mapping[str, np.ndarray]) -> None:
    """The recording's tool clouds must have the model's number of tool points: the first n_tool rows of the
    network's output are read as the tool's (fewer would read environment points, more would drop some)."""
    points = measured["tool_points"].shape[1]
    if points != model.net.n_tool:
        raise PredictError(
            f"measured.tool_points: expected {model.net.n_tool} points per tool (the model's n_tool), found {points}"
        )


def recording_inputs(
    measured: Mapping[str, np.ndarray], markers: MarkerCalibration, frames: Sequence[int]
) -> Iterator[FrameInputs]:
    """FrameInputs of the given frames of a recording's measured arrays (the format's names), in order.

    What evaluate feeds the model of a real frame (stages/datasets.py): tool points placed by `tool_pose`, the
    table of the episode's first frame as the environment, the markers through `markers` (calibration.json as
    the model was trained with it, `MarkerCalibration`), the 5-step marker history of the frame's episode, nominal
    pad marker positions.
    Lazy: one frame at a time, so a caller streams over a long recording.
    """
    frames = np.asarray(frames, dtype=np.int64)
    offsets, episode = measured["frame_offsets"], measured["episode"]
    points_tool = measured["tool_points"].astype(np.float64)
    meshes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for f in frames:
        e = int(episode[f])
        lo, hi = int(offsets[e]), int(offsets[e + 1])
        if e not in meshes:
            m = Environment(table_z=float(measured["table_z"][lo])).mesh()  # the rig knows the table only
            meshes[e] = (np.asarray(m.vertices), np.asarray(m.faces))
        points = place_points_per_frame(points_tool, measured["tool"][f : f + 1], measured["tool_pose"][f : f + 1])[0]
        # calibrated on the float64 markers, as real_source does, before the history is cut
        field = markers(measured["markers"][lo:hi])
        yield frame_inputs(
            points, meshes[e], float(measured["grasp_half_gap"][e]), measured["hand_pose"][f], field, int(f - lo)
        )


def predict(
    model: Model,
    frames: Sequence[FrameInputs],
    rng: np.random.Generator,
    *,
    env_points: int = 512,
    env_radius: float = 0.1,
    batch: int = 16,
    device: str = "cpu",
) -> Prediction:
    """The model's prediction on the frames' tool points.

    rng draws each frame's environment points, frame after frame (evaluate's generator is
    `item_rng(seed, "evaluate", 7)`; commands/predict.py `cloud_rng(seed)` builds it). Batches of `batch`
    frames in order: eval-mode outputs do not depend on the batch in exact arithmetic, but float sums do, so the
    evaluate stage's batch size reproduces its bytes. Call it on consecutive chunks of a multiple of `batch`
    frames with the same rng to stream.
    """
    if not len(frames):
        empty = np.zeros((0, model.net.n_tool))
        return Prediction(empty, np.zeros((0, model.net.n_tool, 3)), empty.astype(bool), empty.astype(bool))
    for f in frames:
        if f.tool_points.shape != (model.net.n_tool, 3):
            raise PredictError(
                f"tool_points: expected shape {(model.net.n_tool, 3)} (the model's n_tool), found {f.tool_points.shape}"
            )
    reference = model.config.tactile_reference  # the marker reference the model was trained with
    samples = [compose_sample(f, model.variant, rng, Augment.none(), env_points, env_radius, reference) for f in frames]
    samples = index_samples(samples, model.net)
    network = model.network.to(device)
    prob, force = predict_batches(network, iterate_batches(samples, batch), device)
    prob, force = prob[:, : model.net.n_tool], force[:, : model.net.n_tool]
    threshold = model.threshold if model.threshold is not None else THRESHOLD
    return Prediction(prob, force, prob >= threshold, prob >= THRESHOLD)
