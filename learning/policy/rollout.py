"""Closed-loop evaluation of policies on scraping: the trials' observations for an agent, paired statistics.

Every variant meets the same trials (the same tools, tables, debris, pads and sensor seeds), so a trial is a
pair and the comparison of two success rates is McNemar's exact test on the discordant trials; success rates
carry Wilson 95 % intervals (the paper's appendix uses Wilson intervals, and Fisher's test on unpaired trials).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from learning.policy.agent import StepInputs
from physics.calibration import MarkerCalibration
from physics.policy_env.peel import PeelTrial, carrot_sdf
from physics.policy_env.peel import oracle_contact as peel_oracle
from physics.policy_env.scrape import (
    Observation,
    Privileged,
    ScrapeOutcome,
    ScrapeTrial,
    TrialRecord,
    eff_norm,
    oracle_contact,
)
from physics.rotations import matrix_to_quat
from physics.stats import mcnemar_exact, wilson_interval


def live_inputs(
    trial: ScrapeTrial | PeelTrial,
    parts: np.ndarray,
    half_gap: float,
    markers: MarkerCalibration,
    oracle: tuple[float, float] | None,
) -> Callable[[Observation, Privileged], StepInputs]:
    """What an agent reads of a live observation: the rig's view, markers calibrated as the models saw them in
    training (`markers`), on peeling the
    rig's scan of the carrot; the world's contact field only for oracle-cf (`oracle`: the labels' (k, half_gap)):
    the table's, or on peeling the carrot's true body and force."""
    peeling = isinstance(trial, PeelTrial)
    sdf = carrot_sdf(trial.carrot) if peeling and oracle is not None else None

    def inputs(obs: Observation, priv: Privileged) -> StepInputs:
        truth = None
        if oracle is not None:
            pose = np.concatenate([priv.tool_pose[:3, 3], matrix_to_quat(priv.tool_pose[:3, :3])])
            if sdf is not None:
                force = priv.body_force if priv.body_force is not None else np.zeros(3)
                truth = peel_oracle(trial.scan_points, pose, sdf, force, *oracle)
            else:
                truth = oracle_contact(trial.scan_points, pose, priv.table_z, priv.force, *oracle)
        return StepInputs(
            trial.scan_points,
            parts,
            obs.tool_pose,
            obs.hand_pose,
            obs.command_pose,
            markers(obs.markers),
            obs.frame,
            obs.table_observed,
            half_gap,
            truth,
            trial.carrot_points.astype(np.float64) if peeling else None,
        )

    return inputs


def mean_actions(action: np.ndarray, step_start: np.ndarray, step_stop: np.ndarray) -> np.ndarray:
    """(S, 6) the demos' action at each control step, averaged over the demos that reached it (the blind
    baseline: the same actions whatever it sees)."""
    n = int((step_stop - step_start).max())
    acc, count = np.zeros((n, action.shape[1])), np.zeros(n)
    for a, b in zip(step_start, step_stop, strict=True):  # one pass per demo, not per step
        acc[: b - a] += action[a:b]
        count[: b - a] += 1
    return acc / count[:, None]


def trace(o: TrialRecord) -> dict[str, list[Any]]:
    """The trial's working end and its surface's normal force at each control step's observed frame and the last
    frame (the report's rollout figure): times in s, positions in m to 10 µm, the force in N to 1 mN. Per step, not
    per frame, so trials.json stays small: a third of the frames shows the same stroke."""
    frames = np.unique(np.append(o.step_frame, len(o.t) - 1))
    return {
        "t": [round(float(v), 4) for v in o.t[frames]],
        "path": [[round(float(v), 5) for v in p] for p in o.edge_path[frames]],
        "force": [round(float(v), 3) for v in o.force_path[frames, 2]],
    }


def records(
    outcomes: Sequence[ScrapeOutcome],
    trials: Sequence[ScrapeTrial],
    splits: Sequence[str],
    max_blade: float,
    frames: Sequence[list[dict[str, Any]]] | None = None,
) -> list[dict[str, Any]]:
    """Per-trial records (Table III's columns per trial); Eff Norm against the longest blade evaluated; `frames`:
    each trial's recorded clouds (field_frames), for the policies that record them."""
    norm = eff_norm(np.array([o.eff for o in outcomes]), np.array([o.blade_width for o in outcomes]), max_blade)
    rows = [
        {
            "split": s,
            "tool": tr.tool_index,
            "table_z": round(tr.table_z, 6),
            "success": o.success,
            "reached": o.reached,
            "slipped": o.slipped,
            "contact_share": round(o.contact_share, 6),
            "eff": round(o.eff, 6),
            "eff_norm": round(float(n), 6),
            "steps": o.steps,
            "trace": trace(o),
        }
        for o, tr, s, n in zip(outcomes, trials, splits, norm, strict=True)
    ]
    if frames is not None:
        for row, f in zip(rows, frames, strict=True):
            row["frames"] = f
    return rows


def split_metrics(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    ok = np.array([r["success"] for r in rows], dtype=bool)
    lo, hi = wilson_interval(int(ok.sum()), len(ok)) if len(ok) else (0.0, 1.0)
    return {
        "trials": len(ok),
        "sr": round(float(ok.mean()) if len(ok) else 0.0, 6),
        "sr_lo": round(lo, 6),
        "sr_hi": round(hi, 6),
        "eff": round(float(np.mean([r["eff"] for r in rows])) if rows else 0.0, 6),
        "eff_norm": round(float(np.mean([r["eff_norm"] for r in rows])) if rows else 0.0, 6),
    }


def table(
    per_policy: Mapping[str, Sequence[Mapping[str, Any]]], reference: str, splits: Sequence[str]
) -> dict[str, Any]:
    """Per policy and split (and `all`): SR with its interval, Eff, Eff Norm, and McNemar's p against `reference`."""
    out: dict[str, Any] = {}
    for name, rows in per_policy.items():
        out[name] = {}
        for split in (*splits, "all"):
            mine = [r for r in rows if split in ("all", r["split"])]
            m = split_metrics(mine)
            if name != reference and reference in per_policy:
                ref = [r for r in per_policy[reference] if split in ("all", r["split"])]
                m["p_vs_" + reference] = round(
                    mcnemar_exact([r["success"] for r in ref], [r["success"] for r in mine]), 6
                )
            out[name][split] = m
    return out
