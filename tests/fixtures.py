"""Hand-made artifacts with known answers, for stage tests that must not depend on pybullet."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from physics.environment import VECTOR_FIELDS, Environment
from physics.pads import PadModel
from physics.plausibility import assess
from pipeline.store import ArtifactWriter
from schemas.dynamics import DYNAMICS, IMPLAUSIBLE_REASONS, PAD_FIELDS, PHASES, TASKS

PAD = PadModel.from_overall(stiffness=1450.0, damping=2.0, normal_ratio=2.0, preload=8.0, half_gap=0.005)


def write_dynamics(
    path: Path,
    heights: list[np.ndarray],
    tools: list[int],
    table_z: float = 0.02,
    contacts: list[list[np.ndarray]] | None = None,
    delta: list[np.ndarray] | None = None,
) -> None:
    """A dynamics artifact whose tools hang upright (identity rotation) with their frame origin at
    table_z + heights[e][f]; optional per-frame contact positions (world) pushing straight up with 1 N each."""
    w = ArtifactWriter(path, DYNAMICS)
    n = [len(h) for h in heights]
    frames = sum(n)
    t = np.concatenate([np.arange(k) / 30.0 for k in n])
    pose = np.zeros((frames, 7))
    pose[:, 2] = table_z + np.concatenate(heights)
    pose[:, 6] = 1.0
    d = np.concatenate(delta) if delta is not None else np.zeros((frames, 6))
    pressure, traction = PAD.marker_loads(d)
    w.write("t", t)
    w.write("session_time", np.arange(frames) / 30.0)
    w.write("episode", np.repeat(np.arange(len(n)), n))
    w.write("tool", np.repeat(tools, n))
    for name in ("tool_pose", "hand_pose", "target_pose"):
        w.write(name, pose)
    w.write("delta", d)
    w.write("delta_dot", np.gradient(d, axis=0) * 30.0 if frames > 1 else d * 0)
    w.write("wrench", d @ PAD.stiffness().T)
    w.write("pressure", pressure)
    w.write("traction", traction)
    w.write("slip_velocity", np.zeros((frames, 2, 63, 2)))
    per_frame = [c for ep in (contacts or [[np.zeros((0, 3))] * k for k in n]) for c in ep]
    phase = np.array([1 if len(c) else 0 for c in per_frame], dtype=np.int8)
    w.write("phase", phase)
    w.write_ragged(
        "contact_offsets",
        {
            "contact_pos_world": per_frame,
            "contact_pos_tool": [c - pose[i, :3] for i, c in enumerate(per_frame)],
            "contact_normal": [np.tile([0.0, 0.0, 1.0], (len(c), 1)) for c in per_frame],
            "contact_normal_force": [np.ones(len(c)) for c in per_frame],
            "contact_friction": [np.zeros((len(c), 2)) for c in per_frame],
            "contact_friction_dir": [np.zeros((len(c), 2, 3)) for c in per_frame],
            "contact_distance": [np.zeros(len(c)) for c in per_frame],
            "contact_hull": [np.zeros(len(c), dtype=np.int16) for c in per_frame],
            "contact_env": [np.zeros(len(c), dtype=np.int8) for c in per_frame],
        },
    )
    w.write("frame_offsets", np.concatenate([[0], np.cumsum(n)]))
    w.write("episode_tool", np.array(tools))
    w.write("episode_task", np.zeros(len(n), dtype=np.int8))
    w.write("table_z", np.full(len(n), table_z))
    w.write("environment", np.stack([Environment(table_z=table_z).to_vector() for _ in n]))
    w.write("pad", np.tile([getattr(PAD, f) for f in PAD_FIELDS], (len(n), 1)))
    w.write("gains", np.tile([500.0, 40.0], (len(n), 1)))
    offsets = np.concatenate([[0], np.cumsum(n)])
    verdicts = [assess(d[a:b] @ PAD.stiffness().T, d[a:b], PAD) for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
    w.write("implausible", np.array([v.implausible for v in verdicts], dtype=bool))
    w.write("implausible_reason", np.array([v.code for v in verdicts], dtype=np.int8))
    w.write("grip_utilization", np.array([v.grip_utilization for v in verdicts]))
    w.write("pad_disagreement", np.array([v.disagreement for v in verdicts]))
    w.set_attrs(
        phase_names=list(PHASES),
        task_names=list(TASKS),
        environment_fields=list(VECTOR_FIELDS),
        pad_fields=list(PAD_FIELDS),
        record_hz=30.0,
        implausible_reasons=list(IMPLAUSIBLE_REASONS),
    )
    w.finalize({"stage": "fixture"})
