"""Frames for training and evaluation, read from the artifacts (the I/O side of learning.samples).

One source per side: the simulator's (dynamics, tactile, sim labels) and the rig's (measured, real
labels, calibration). The episode splits come from learning.splits with a generator keyed only on the
global seed, so every train@<variant> and evaluate see the same split. The simulator's implausible episodes
(dynamics `implausible`, physics.plausibility) are in no split: drawn first, then dropped, so a flag moves no
other episode between splits.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from learning.model_dir import ModelConfig
from learning.samples import FrameInputs, frame_inputs
from learning.splits import real_splits, sim_splits
from physics.calibration import CalibrationError, MarkerCalibration
from physics.environment import Environment
from physics.labels import place_points_per_frame
from pipeline.errors import UserError, warn
from pipeline.runtime import item_rng
from pipeline.store import Artifact
from schemas.dynamics import IMPLAUSIBLE_REASONS, PAD_FIELDS
from schemas.params import Params, TrainParams


@dataclass
class Source:
    """Per-frame arrays of one side and the episodes they belong to; labels read only where asked."""

    kind: str  # "sim" | "real"
    episode: np.ndarray  # (F,)
    offsets: np.ndarray  # (E + 1,)
    points_tool: np.ndarray  # (tools, P, 3)
    tool: np.ndarray  # (F,)
    tool_pose: np.ndarray  # (F, 7)
    hand_pose: np.ndarray  # (F, 7)
    half_gap: np.ndarray  # (E,)
    markers: np.ndarray  # (F, 2, 63, 3) in the simulator's scale
    environments: list[Environment]  # (E,)
    labels: Artifact  # arrays prob (F, P), force (F, P, 3)
    usable: np.ndarray  # (F,) frames with labels worth scoring
    episode_tool: np.ndarray  # (E,)
    episode_category: np.ndarray  # (E,)
    normals_tool: np.ndarray | None = None  # (tools, P, 3) outward normals (sim: the one-sided views of train.geometry)
    excluded: np.ndarray | None = None  # (E,) bool: episodes in no split (sim: implausible ones)
    excluded_reason: np.ndarray | None = None  # (E,) the reasons' bits (IMPLAUSIBLE_REASONS' order)
    _meshes: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def mesh(self, e: int) -> tuple[np.ndarray, np.ndarray]:
        if e not in self._meshes:
            m = self.environments[e].mesh()
            self._meshes[e] = (np.asarray(m.vertices), np.asarray(m.faces))
        return self._meshes[e]

    @cached_property
    def episode_table_z(self) -> np.ndarray:
        return np.array([env.table_z for env in self.environments])

    def frames_of(self, episodes: np.ndarray, labelled_only: bool = True) -> np.ndarray:
        """The episodes' frames: those with usable labels (training), or every one (`labelled_only` False: a score
        against the oracle, which must not select its frames by whether the pseudo-labeller succeeded)."""
        return np.flatnonzero(np.isin(self.episode, episodes) & (self.usable | (not labelled_only)))

    def left_out(self) -> dict[str, Any] | None:
        """The episodes in no split, their frames and how many each reason flagged; None when there are none."""
        if self.excluded is None or not self.excluded.any():
            return None
        episodes = np.flatnonzero(self.excluded)
        bits = self.excluded_reason[episodes] if self.excluded_reason is not None else np.zeros(len(episodes), int)
        return {
            "episodes": [int(e) for e in episodes],
            "frames": int(np.isin(self.episode, episodes).sum()),
            "reasons": {r: int(((bits >> i) & 1).sum()) for i, r in enumerate(IMPLAUSIBLE_REASONS)},
        }

    def inputs(self, frames: np.ndarray) -> list[FrameInputs]:
        """FrameInputs of the given frames (labels read for those rows only, chunk by chunk)."""
        frames = np.sort(np.asarray(frames, dtype=np.int64))
        points = place_points_per_frame(self.points_tool, self.tool[frames], self.tool_pose[frames])
        prob = self.labels.array("prob").get_orthogonal_selection((frames,))
        force = self.labels.array("force").get_orthogonal_selection((frames,))
        normals = None
        if self.normals_tool is not None:  # turned by the pose, not moved
            turn = np.concatenate([np.zeros((len(frames), 3)), self.tool_pose[frames, 3:]], axis=1)
            normals = place_points_per_frame(self.normals_tool, self.tool[frames], turn)
        out = []
        for k, f in enumerate(frames):
            e = int(self.episode[f])
            lo, hi = int(self.offsets[e]), int(self.offsets[e + 1])
            out.append(
                frame_inputs(
                    points[k],
                    self.mesh(e),
                    float(self.half_gap[e]),
                    self.hand_pose[f],
                    self.markers[lo:hi],
                    int(f - lo),
                    prob[k],
                    force[k],
                    None if normals is None else normals[k],
                )
            )
        return out


#: the artifacts sim_source reads, in the order of its arguments: `sim_source(*map(ctx.read, SIM_INPUTS))`
SIM_INPUTS = ("tools", "dynamics", "tactile", "label_prob", "label_force")


def sim_source(tools: Artifact, dyn: Artifact, tac: Artifact, label_prob: Artifact, label_force: Artifact) -> Source:
    ep_tool = dyn.numpy("episode_tool")
    return Source(
        kind="sim",
        episode=dyn.numpy("episode"),
        offsets=dyn.numpy("frame_offsets"),
        points_tool=tools.numpy("points").astype(np.float64),
        tool=dyn.numpy("tool"),
        tool_pose=dyn.numpy("tool_pose"),
        hand_pose=dyn.numpy("hand_pose"),
        half_gap=dyn.numpy("pad")[:, PAD_FIELDS.index("half_gap")],
        markers=tac.numpy("markers"),
        environments=[Environment.from_vector(v) for v in dyn.numpy("environment")],
        labels=_SimLabels(label_prob, label_force),
        usable=np.ones(len(dyn.numpy("t")), dtype=bool),
        episode_tool=ep_tool,
        episode_category=tools.numpy("category")[ep_tool],
        normals_tool=tools.numpy("normals").astype(np.float64),
        excluded=dyn.numpy("implausible").astype(bool),
        excluded_reason=dyn.numpy("implausible_reason").astype(np.int64),
    )


def marker_calibration(calibration: Mapping[str, Any], p: TrainParams) -> MarkerCalibration:
    """How the rig's markers reach the models (`train.tactile_calibration`), from calibration.json; a scalar
    session asked for its matrices gives the scalar, with a warning."""
    try:
        out = MarkerCalibration.of(calibration, p.tactile_calibration)
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
    if out.how != p.tactile_calibration:
        warn(
            "train.tactile_calibration: matrix asked, but real/calibration.json is a scalar calibration (a one-axis "
            "session, format 1): the models see the markers times the scalar"
        )
    return out


def check_model_calibration(config: ModelConfig, markers: MarkerCalibration, where: str) -> None:
    """A model fed markers calibrated otherwise than in its training reads another sensor: refused."""
    if config.tactile_calibration != markers.how:
        raise UserError(
            f"{where}: cloud.tactile_calibration: expected {markers.how!r} (train.tactile_calibration with this "
            f"calibration), found {config.tactile_calibration!r} in the model's config.json; retrain it"
        )


def real_source(m: Artifact, labels: Artifact, markers: MarkerCalibration) -> Source:
    """The rig's frames: `measured`, `real_labels`, the markers through calibration.json (`marker_calibration`)."""
    off = m.numpy("frame_offsets")
    table = m.numpy("table_z")
    ep_tool = m.numpy("episode_tool")
    return Source(
        kind="real",
        episode=m.numpy("episode"),
        offsets=off,
        points_tool=m.numpy("tool_points").astype(np.float64),
        tool=m.numpy("tool"),
        tool_pose=m.numpy("tool_pose"),
        hand_pose=m.numpy("hand_pose"),
        half_gap=m.numpy("grasp_half_gap"),
        markers=markers(m.numpy("markers")),  # calibrated to the simulator's scale
        environments=[Environment(table_z=float(table[lo])) for lo in off[:-1]],  # the rig knows the table only
        labels=labels,
        usable=labels.numpy("valid") == 1,
        episode_tool=ep_tool,
        episode_category=m.numpy("tool_category")[ep_tool],
    )


class _SimLabels:
    """label_prob.prob and label_force.force behind one `array(name)` like a single artifact."""

    def __init__(self, prob: Artifact, force: Artifact) -> None:
        self._arrays = {"prob": prob.array("prob"), "force": force.array("force")}

    def array(self, name: str):
        return self._arrays[name]


def splits(source: Source, p: Params) -> dict[str, np.ndarray]:
    """Episode splits of a source: the same for every variant and for evaluation; excluded episodes in none."""
    drawn = _drawn_splits(source, p)
    if source.excluded is None:
        return drawn
    return {name: episodes[~source.excluded[episodes]] for name, episodes in drawn.items()}


def _drawn_splits(source: Source, p: Params) -> dict[str, np.ndarray]:
    rng = item_rng(p.seed, "splits", 0 if source.kind == "sim" else 1)
    # train.val_fraction sizes the *test* split (its name predates it; docs/decisions.md #28)
    if source.kind == "sim":
        return sim_splits(source.episode_tool, p.train.val_fraction, rng, source.episode_category)
    return real_splits(
        source.episode_category,
        source.episode_table_z,
        p.episodes.table_heights,
        p.episodes.held_out_heights,
        p.train.val_fraction,
        rng,
    )


def draw_frames(rng: np.random.Generator, candidates: np.ndarray, n: int) -> np.ndarray:
    """Up to n of the candidate frames, drawn without replacement, in frame order."""
    return np.sort(rng.permutation(candidates)[: min(n, len(candidates))])
