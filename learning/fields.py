"""The SCField export's arrays (docs/fields-format.md): a model's contact field on frames, streamed in chunks,
joined with the semantic field's part probabilities of the frame's tool. NumPy in, NumPy out: the stage
(stages/fields.py) reads the artifacts and writes the zarr."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from itertools import islice

import numpy as np

from learning.predict import Model, predict
from learning.samples import FrameInputs
from physics.labels import place_points_per_frame

#: batches per `predict` call: a multiple of the batch keeps the bytes of one call over all frames
CHUNK_BATCHES = 8


def _chunks(frames: Iterable[FrameInputs], size: int) -> Iterator[list[FrameInputs]]:
    it = iter(frames)
    while chunk := list(islice(it, size)):
        yield chunk


def predict_field(
    model: Model,
    frames: Iterable[FrameInputs],
    rng: np.random.Generator,
    *,
    env_points: int,
    env_radius: float,
    batch: int,
    advance: Callable[[int], None] = lambda n: None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(contact_prob (F, P), force (F, P, 3), contact (F, P) at the model's threshold) of the frames, in order.

    `learning.predict.predict` on chunks of CHUNK_BATCHES batches with one rng: the bytes of a single call over
    every frame (its docstring), so of `scf predict` and evaluate's path on the same frames and generator.
    """
    probs, forces, decisions = [], [], []
    for chunk in _chunks(frames, CHUNK_BATCHES * batch):
        pred = predict(model, chunk, rng, env_points=env_points, env_radius=env_radius, batch=batch)
        probs.append(pred.prob.astype(np.float32))
        forces.append(pred.force.astype(np.float32))
        decisions.append(pred.decision)
        advance(len(chunk))
    if not probs:
        n = model.net.n_tool
        return np.zeros((0, n), np.float32), np.zeros((0, n, 3), np.float32), np.zeros((0, n), bool)
    return np.concatenate(probs), np.concatenate(forces), np.concatenate(decisions)


def episode_rows(episode: np.ndarray) -> dict[str, np.ndarray]:
    """episode_id, episode_start, episode_stop of the exported rows' episodes (rows grouped by episode, in order)."""
    if len(episode) and np.any(np.diff(episode) < 0):
        raise ValueError("episode: expected the exported frames in episode order, found a decrease")
    ids, start = np.unique(episode, return_index=True)
    stop = np.append(start[1:], len(episode))
    return {
        "episode_id": ids.astype(np.int64),
        "episode_start": start.astype(np.int64),
        "episode_stop": stop.astype(np.int64),
    }


def field_arrays(
    frames: np.ndarray,
    episode: np.ndarray,
    offsets: np.ndarray,
    t: np.ndarray,
    tool: np.ndarray,
    tool_pose: np.ndarray,
    points_tool: np.ndarray,
    part_prob: np.ndarray,
) -> dict[str, np.ndarray]:
    """Every array of the export but the prediction's, for the source's `frames` (sorted).

    episode, t, tool, tool_pose are the source's per-frame arrays, offsets its episodes' frame offsets,
    points_tool (tools, P, 3) its tools' points, part_prob (tools, P, K) their part probabilities. xyz_world is
    what the model saw: the float64 tool points placed by the frame's pose (`place_points_per_frame`).
    """
    frames = np.asarray(frames, dtype=np.int64)
    ep, tl = episode[frames].astype(np.int64), tool[frames].astype(np.int64)
    world = place_points_per_frame(points_tool.astype(np.float64), tl, tool_pose[frames])
    return {
        "frame": frames,
        "episode": ep,
        "frame_in_episode": frames - offsets[ep].astype(np.int64),
        "time": t[frames].astype(np.float64),
        "tool": tl,
        "xyz_world": world.astype(np.float32),
        "xyz_tool": points_tool[tl].astype(np.float32),
        "part_prob": part_prob[tl].astype(np.float32),
        **episode_rows(ep),
    }
