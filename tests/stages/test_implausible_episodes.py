"""Implausible sim episodes (physics.plausibility): `simulate` writes their flags into dynamics.zarr, and the splits
that training and evaluation draw from leave them out, drawn as before otherwise."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from physics.environment import Environment
from physics.pads import PadModel
from physics.plausibility import REASONS, assess
from physics.scene import EpisodeRecord, EpisodeSpec
from pipeline.store import ArtifactWriter, open_artifact
from schemas.dynamics import DYNAMICS
from schemas.params import Params
from stages.datasets import Source, splits
from stages.report import sim_episodes_html
from stages.simulate import write_dynamics
from stages.train import _side
from tests.fixtures import PAD


def _record(frames: int, jammed: bool) -> EpisodeRecord:
    """An episode held at rest in the pads (2 x 8 N preload); jammed: for its last 10 frames 12 N across them and
    10 N along them, more than mu (2 P - 12 N) = 4 N holds, while the pads feel none of it."""
    delta = np.tile([0.0, 0.0, -0.03e-3, 0.0, 0.0, 0.0], (frames, 1))
    wrench = delta @ PAD.stiffness().T
    if jammed:
        wrench[-10:, 1], wrench[-10:, 2] = -12.0, 10.0
    pressure, traction = PAD.marker_loads(delta)
    z3, z0 = np.zeros((0, 3)), np.zeros(0)
    return EpisodeRecord(
        t=np.arange(frames) / 30.0,
        tool_pose=np.tile([0, 0, 0.1, 0, 0, 0, 1.0], (frames, 1)),
        hand_pose=np.tile([0, 0, 0.15, 0, 0, 0, 1.0], (frames, 1)),
        target_pose=np.tile([0, 0, 0.15, 0, 0, 0, 1.0], (frames, 1)),
        delta=delta,
        delta_dot=np.zeros((frames, 6)),
        wrench=wrench,
        pressure=pressure,
        traction=traction,
        slip_velocity=np.zeros((frames, 2, 63, 2)),
        phase=np.zeros(frames, dtype=np.int8),
        contact_offsets=np.zeros(frames + 1, dtype=np.int64),
        contact_pos_tool=z3,
        contact_pos_world=z3,
        contact_normal=z3,
        contact_normal_force=z0,
        contact_friction=np.zeros((0, 2)),
        contact_friction_dir=np.zeros((0, 2, 3)),
        contact_distance=z0,
        contact_hull=np.zeros(0, dtype=np.int16),
        contact_env=np.zeros(0, dtype=np.int8),
        pad=PAD,
    )


def test_the_flags_round_trip_through_the_dynamics_artifact(tmp_path: Path) -> None:
    spec = EpisodeSpec(category="crayon", task="draw", environment=Environment(table_z=0.0))
    records = [_record(40, jammed=False), _record(30, jammed=True), _record(20, jammed=False)]
    w = ArtifactWriter(tmp_path / "dynamics.zarr", DYNAMICS)
    verdicts = write_dynamics(w, [(0, spec), (1, spec), (0, spec)], records, 30.0)
    w.finalize({"stage": "test"})
    art = open_artifact(tmp_path / "dynamics.zarr", DYNAMICS)
    assert [v.implausible for v in verdicts] == [False, True, False]
    assert art.numpy("implausible").tolist() == [False, True, False]
    assert art.attrs["implausible_reasons"] == list(REASONS)
    bits = art.numpy("implausible_reason")
    assert [[r for i, r in enumerate(REASONS) if b >> i & 1] for b in bits] == [
        [],
        ["grip_limit", "pad_disagreement"],
        [],
    ]
    # what is stored is what the checks give on the stored arrays
    off, wrench, delta = art.numpy("frame_offsets"), art.numpy("wrench"), art.numpy("delta")
    again = [assess(wrench[a:b], delta[a:b], PAD) for a, b in zip(off[:-1], off[1:], strict=True)]
    np.testing.assert_array_equal(art.numpy("grip_utilization"), [v.grip_utilization for v in again])
    np.testing.assert_array_equal(art.numpy("pad_disagreement"), [v.disagreement for v in again])
    assert art.numpy("grip_utilization")[1] > 1.0 > art.numpy("grip_utilization")[0]
    # and what the report's data-quality chapter says of it
    page = sim_episodes_html(art)
    assert page is not None and "1 of 3 simulated episodes implausible" in page
    assert "<li>episode 1: grip limit, pad disagreement (peak grip utilization 2.50" in page


def test_the_tiny_simulate_stores_what_its_episodes_show(tiny_pipeline: Path) -> None:
    """The stage's own run: each stored verdict is the checks' on the stored arrays (none flagged on the tiny
    config, whose bytes tests/integration/test_bytes.py holds)."""
    art = open_artifact(tiny_pipeline / "artifacts/sim/dynamics.zarr", DYNAMICS)
    off, wrench, delta, pads = (art.numpy(n) for n in ("frame_offsets", "wrench", "delta", "pad"))
    spans = zip(off[:-1], off[1:], strict=True)
    again = [assess(wrench[a:b], delta[a:b], PadModel(*pads[e])) for e, (a, b) in enumerate(spans)]
    assert art.numpy("implausible").tolist() == [v.implausible for v in again] == [False] * (len(off) - 1)
    np.testing.assert_array_equal(art.numpy("grip_utilization"), [v.grip_utilization for v in again])
    assert "notes" not in art.provenance and sim_episodes_html(art) is None  # a clean run says nothing


def _source(excluded: np.ndarray | None) -> Source:
    """12 sim episodes of 6 tools (2 per category), 5 frames each: what splits and the frame draw read."""
    episode_tool = np.repeat(np.arange(6), 2)
    episode = np.repeat(np.arange(12), 5)
    return Source(
        kind="sim",
        episode=episode,
        offsets=np.arange(13) * 5,
        points_tool=np.zeros((6, 4, 3)),
        tool=episode_tool[episode],
        tool_pose=np.zeros((60, 7)),
        hand_pose=np.zeros((60, 7)),
        half_gap=np.full(12, 0.005),
        markers=np.zeros((60, 2, 63, 3)),
        environments=[Environment(table_z=0.0)] * 12,
        labels=None,  # the splits and the frame draw read no label
        usable=np.ones(60, dtype=bool),
        episode_tool=episode_tool,
        episode_category=episode_tool // 2,
        excluded=excluded,
        excluded_reason=None if excluded is None else excluded.astype(np.int64) * 0b11,
    )


def test_training_and_evaluation_draw_no_frame_of_a_flagged_episode() -> None:
    params = Params()
    clean = splits(_source(None), params)
    flagged = clean["train"][1]  # an episode every variant would have fitted on
    excluded = np.zeros(12, dtype=bool)
    excluded[flagged] = True
    src = _source(excluded)
    got = splits(src, params)
    # the split is drawn before the flagged episode is dropped: no other episode moves
    assert got["train"].tolist() == [e for e in clean["train"] if e != flagged]
    assert got["test"].tolist() == clean["test"].tolist()
    rngs = [np.random.default_rng(i) for i in range(3)]
    side = _side(src, params, 1000, *rngs)
    assert len(side.fit) and not np.isin(src.episode[side.fit], [flagged]).any()
    assert not np.isin(src.episode[side.calibration], [flagged]).any()
    assert len(side.fit) + len(side.calibration) == 5 * len(got["train"])  # all the others' frames, none lost
    assert src.left_out() == {"episodes": [int(flagged)], "frames": 5, "reasons": dict.fromkeys(REASONS, 1)}
    assert _source(None).left_out() is None and _source(np.zeros(12, dtype=bool)).left_out() is None


def test_a_flagged_test_episode_leaves_the_sim_score() -> None:
    params = Params()
    clean = splits(_source(None), params)
    excluded = np.isin(np.arange(12), clean["test"][:1])
    got = splits(_source(excluded), params)
    assert got["test"].tolist() == clean["test"][1:].tolist() and got["train"].tolist() == clean["train"].tolist()
