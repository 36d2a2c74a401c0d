"""The clouds a closed-loop trial records for the report (trials.json's `frames`): the per-point observation the
policy was fed at a few control steps fixed in advance, quantised to the trace's steps so trials.json stays small.
Light on purpose (no torch): the report decodes them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from learning.policy.features import PolicyVariant, channel_columns

#: the policies whose clouds a trial records at FRAME_FRACTIONS of its steps: the report's rollout figure's pair
#: (report/policy.py), the only trained policies it shows
FRAME_POLICIES = ("scfields", "vision-only")
#: early, mid and late in a trial, as fractions of the task's configured steps: fixed before any rollout, not
#: chosen by what the frames show
FRAME_FRACTIONS = (0.25, 0.5, 0.75)
#: what one count of a frame's integers is: 10 µm, a thousandth of probability, 1 mN (the trace's steps)
FRAME_UNITS = {"xyz_10um": 1e-5, "prob_permille": 1e-3, "force_mN": 1e-3}


def frame_steps(steps: int) -> tuple[int, ...]:
    """The control steps (0-based) a trial of `steps` steps records its cloud at."""
    return tuple(sorted({int(f * steps) for f in FRAME_FRACTIONS}))


def quantise(values: np.ndarray, unit: float) -> str:
    """Values as integer counts of `unit`, space-separated: one JSON string stays one line of trials.json's
    indented JSON, where a list would take a line per number."""
    counts = np.rint(np.asarray(values, dtype=np.float64).ravel() / unit).astype(np.int64)
    return " ".join(map(str, counts.tolist()))


def dequantise(text: str, unit: float) -> np.ndarray:
    return np.array(text.split(), dtype=np.int64) * unit


def field_frame(variant: PolicyVariant, step: int, t: float, c: np.ndarray) -> dict[str, Any]:
    """One recorded step of the cloud `c` the policy was fed (N, 3 + width): every point's xyz, the kinds' counts
    (tool, surface, markers: the cloud's order) and, where the variant has them, the tool points' contact
    probability and force magnitude (the cloud's field is zero elsewhere)."""
    counts = c[:, channel_columns(variant, "kind")].sum(axis=0).astype(np.int64)
    n_tool = int(counts[0])
    row: dict[str, Any] = {
        "step": step,
        "t": round(t, 4),
        "kind": counts.tolist(),
        "xyz_10um": quantise(c[:, :3], FRAME_UNITS["xyz_10um"]),
    }
    if "prob" in variant.channels:
        row["prob_permille"] = quantise(c[:n_tool, channel_columns(variant, "prob")], FRAME_UNITS["prob_permille"])
    if "force" in variant.channels:
        force = np.linalg.norm(c[:n_tool, channel_columns(variant, "force")], axis=1)
        row["force_mN"] = quantise(force, FRAME_UNITS["force_mN"])
    return row


def field_frames(variant: PolicyVariant, clouds: Mapping[int, np.ndarray], times: np.ndarray) -> list[dict[str, Any]]:
    """The frames of a trial's recorded clouds (PolicyAgent.frames), in step order, each at its step's time
    (`times` (S,) s: each step's observed frame's, TrialRecord.t[step_frame]); a step the trial did not reach has
    none."""
    return [field_frame(variant, k, float(times[k]), clouds[k]) for k in sorted(clouds)]


def frame_arrays(row: Mapping[str, Any]) -> dict[str, Any]:
    """A recorded frame back in SI units: its step and time (s), xyz (N, 3) m, kind counts, prob and force (N) on
    the tool points or None where the variant has no such channel."""
    out: dict[str, Any] = {"step": int(row["step"]), "t": float(row["t"]), "kind": [int(n) for n in row["kind"]]}
    out["xyz"] = dequantise(row["xyz_10um"], FRAME_UNITS["xyz_10um"]).reshape(-1, 3)
    for key, name in (("prob_permille", "prob"), ("force_mN", "force")):
        out[name] = dequantise(row[key], FRAME_UNITS[key]) if key in row else None
    return out
