"""Runs of the benchmark at several training seeds: each run's per-frame scores, the spread over seeds, and the
paper's orderings judged over seeds × episodes (docs/decisions.md #53).

A run is the rows of its evaluate stage's frames.zarr (schemas/evaluation.py): per (split, variant, frame) the
counts and squared force errors against the truth the tables use (the oracle on a real split where the world
has one, else the pseudo-GT on the frames with a valid label). From them each split's FrameScores rebuild as
the evaluate stage judged its orderings, so runs at other training seeds compare frame by frame.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from learning.evaluation import FrameScores, point_estimates, subset_scores
from learning.orderings import ORDERINGS, Ordering, judge_ordering

#: the splits the tables and the orderings score (the peelers are qualitative)
SCORED = ("sim", "real_scraper", "real_crayon")
#: the per-seed summary's metrics (f1_cal beside f1: how much of the spread the threshold makes)
SUMMARY = ("f1", "f1_cal", "force_nmse")
#: where touch alone can tell (learning/near_surface.py): aligned against the models without touch or without sim
NEAR_SURFACE: tuple[Ordering, ...] = tuple(
    Ordering(
        f"near_surface_{worse.replace('-', '_')}_{split.removeprefix('real_')}",
        f"aligned > {worse} on the near-surface frames of {split.replace('_', ' ')}s",
        split,
        "f1",
        "aligned",
        worse,
        ">",
        "the benchmark's own test: only touch tells a light touch from a hover there",
    )
    for split in ("real_scraper", "real_crayon")
    for worse in ("no-tactile", "real-only")
)
#: the frames.zarr rows a run's scores rebuild from
NEEDED = ("split", "variant", "frame", "episode", "counts", "counts_cal", "force_sq_err", "force_sq_err_oracle")
NEEDED += ("force_gt_sq", "points")
#: rows read where a run has them (runs of eval_frames version 2 lack the near-surface cut)
OPTIONAL = ("near_surface",)


@dataclass(frozen=True)
class SplitRun:
    """One split of one run: the frames scored against the truth (in the run's order), and each variant's scores."""

    frame: np.ndarray
    episode: np.ndarray
    truth: str  # "oracle" or "labels" (the pseudo-GT on a real split, the simulator's labels on sim)
    scores: dict[str, FrameScores]
    near: np.ndarray | None = None  # (F,) bool: the near-surface frames (runs whose rows predate the cut: None)


def split_runs(
    rows: Mapping[str, np.ndarray], split_names: Sequence[str], variant_names: Sequence[str]
) -> dict[str, SplitRun]:
    """{split: SplitRun} of one run's frames.zarr rows. A row scored against the oracle has a finite
    force_sq_err_oracle; a row without any truth (no valid pseudo-label, no oracle) a NaN force_gt_sq."""
    missing = [k for k in NEEDED if k not in rows]
    if missing:
        raise ValueError(f"expected the rows {', '.join(NEEDED)}, found {', '.join(missing)} missing")
    out: dict[str, SplitRun] = {}
    for split in SCORED:
        if split not in split_names:
            continue
        at_split = rows["split"] == split_names.index(split)
        first: tuple[np.ndarray, np.ndarray] | None = None
        near: np.ndarray | None = None
        scores: dict[str, FrameScores] = {}
        truth = "labels"
        for vi, variant in enumerate(variant_names):
            sel = at_split & (rows["variant"] == vi)
            sel &= np.isfinite(rows["force_gt_sq"])
            if not sel.any():
                continue
            oracle = bool(np.isfinite(rows["force_sq_err_oracle"][sel]).all())
            truth = "oracle" if oracle else "labels"
            counts, cal = rows["counts"][sel], rows["counts_cal"][sel]
            scores[variant] = FrameScores(
                tp=counts[:, 0],
                fp=counts[:, 1],
                fn=counts[:, 2],
                sq_err=rows["force_sq_err_oracle" if oracle else "force_sq_err"][sel],
                gt_sq=rows["force_gt_sq"][sel],
                points=rows["points"][sel],
                tp_cal=cal[:, 0],
                fp_cal=cal[:, 1],
                fn_cal=cal[:, 2],
            )
            here = (rows["frame"][sel], rows["episode"][sel])
            if first is None:
                first = here
                cut = rows["near_surface"][sel] if "near_surface" in rows else None
                near = None if cut is None or np.any(cut < 0) else cut == 1
            elif len(here[0]) != len(first[0]) or np.any(here[0] != first[0]):
                raise ValueError(f"{split}: {variant}: expected the frames of {variant_names[0]}, found others")
        if first is not None:
            out[split] = SplitRun(frame=first[0], episode=first[1], truth=truth, scores=scores, near=near)
    return out


def check_same_frames(runs: Mapping[str, Mapping[str, SplitRun]]) -> None:
    """Every run scores the same frames of every split, against the same truth, with the same variants: the
    seeds then differ in training only. Raises ValueError naming the run, split and field."""
    names = list(runs)
    if not names:
        return
    ref_name, ref = names[0], runs[names[0]]
    for name in names[1:]:
        run = runs[name]
        if set(run) != set(ref):
            raise ValueError(f"{name}: splits: expected {sorted(ref)} (as {ref_name}), found {sorted(run)}")
        for split, r in run.items():
            e = ref[split]
            for field, want, got in (
                ("frames", len(e.frame), len(r.frame)),
                ("truth", e.truth, r.truth),
                ("variants", sorted(e.scores), sorted(r.scores)),
                (
                    "near-surface cut",
                    "absent" if e.near is None else "present",
                    "absent" if r.near is None else "present",
                ),
            ):
                if want != got:
                    raise ValueError(f"{name}: {split}: {field}: expected {want} (as {ref_name}), found {got}")
            pairs = [("frame", e.frame, r.frame), ("episode", e.episode, r.episode)]
            if e.near is not None and r.near is not None:
                pairs.append(("near_surface", e.near.astype(int), r.near.astype(int)))
            for field, want_a, got_a in pairs:
                if np.any(want_a != got_a):
                    k = int(np.argmax(want_a != got_a))
                    raise ValueError(
                        f"{name}: {split}: {field} (row {k}): expected {int(want_a[k])} (as {ref_name}), found "
                        f"{int(got_a[k])}: another evaluate seed, frame count or split; rerun at the same params"
                    )


def spread(values: Sequence[float]) -> dict[str, float]:
    """mean, SD over the runs (n − 1: the seeds are a sample of the seeds one could train at), min, max and n;
    NaN where a run has no value (a variant without a probability head has no F1)."""
    v = np.asarray(values, dtype=float)
    nan = float("nan")
    if not v.size or not np.isfinite(v).all():
        return {"mean": nan, "sd": nan, "min": nan, "max": nan, "n": float(v.size)}
    sd = float(np.std(v, ddof=1)) if v.size > 1 else nan
    if sd < 1e-12 * max(1.0, float(np.abs(v).max())):  # equal runs: the mean's rounding is no spread
        sd = 0.0
    return {"mean": float(v.mean()), "sd": sd, "min": float(v.min()), "max": float(v.max()), "n": float(v.size)}


def seed_summary(runs: Sequence[Mapping[str, SplitRun]]) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
    """{split: {variant: {metric: spread over the runs}}} of each run's point value (SUMMARY's metrics)."""
    out: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for split in runs[0] if runs else {}:
        out[split] = {}
        for variant in runs[0][split].scores:
            points = [point_estimates(r[split].scores[variant]) for r in runs]
            out[split][variant] = {m: spread([p[m] for p in points]) for m in SUMMARY}
    return out


def judge_over_seeds(
    runs: Sequence[Mapping[str, SplitRun]], draws: int, seed: int, level: float
) -> list[dict[str, Any]]:
    """Every ordering on the runs (one per training seed, the same frames): judge_ordering over seeds ×
    episodes, paired by seed (every variant has the runs' seed list) and by episode; stream i per ordering."""
    out = []
    for i, o in enumerate(ORDERINGS):
        if not runs or o.split not in runs[0]:
            continue
        scores = {v: [r[o.split].scores[v] for r in runs] for v in runs[0][o.split].scores}
        out.append(judge_ordering(o, scores, runs[0][o.split].episode, draws, np.random.default_rng([seed, i]), level))
    return out


def judge_near_surface(
    runs: Sequence[Mapping[str, SplitRun]], draws: int, seed: int, level: float
) -> list[dict[str, Any]]:
    """NEAR_SURFACE's contrasts on each split's near-surface frames, over seeds × episodes as judge_over_seeds;
    none where the runs carry no near-surface cut or a split has no near frame."""
    out = []
    for i, o in enumerate(NEAR_SURFACE):
        first = runs[0].get(o.split) if runs else None
        if first is None or first.near is None or not first.near.any():
            continue
        mask = first.near
        scores = {v: [subset_scores(r[o.split].scores[v], mask) for r in runs] for v in first.scores}
        rng = np.random.default_rng([seed, len(ORDERINGS) + i])
        out.append(judge_ordering(o, scores, first.episode[mask], draws, rng, level))
    return out
