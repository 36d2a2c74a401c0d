"""The diagnose loop's file (loop.json, written by `scf loop record`) as a table: marker RMSE and contact F1
per step with intervals, and sim-only's recovery of its gap to aligned (the report's panel, `scf loop show`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

#: the variants and splits a step keeps (the loop's claim is about sim-only, measured against aligned)
VARIANTS = ("sim-only", "aligned")
SPLITS = ("sim", "real_scraper", "real_crayon")
#: where `scf loop record` keeps the steps: the project root, beside params.yaml (a dependency of the report)
LOOP = "loop.json"
LABELS = {"real_scraper": "real scrapers", "real_crayon": "real crayons"}


def load_loop(path: Path) -> dict[str, Any]:
    """The loop file's document ({"steps": []} when there is none); ValueError naming the file if malformed."""
    if not path.is_file():
        return {"steps": []}
    try:
        doc = json.loads(path.read_text())
        if not isinstance(doc.get("steps"), list):
            raise ValueError("no `steps` list")
    except (json.JSONDecodeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{path}: expected a loop file with a `steps` list, found {exc}") from None
    return doc


def train_seed(record: dict[str, Any]) -> int:
    """The training seed a step's record was made at (records before seed repeats: 0)."""
    return int(record.get("model", {}).get("train_seed", 0))


def grouped(steps: list[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    """The loop file's records as steps: the records of one name (one per training seed), in recorded order."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for s in steps:
        groups.setdefault(s["name"], []).append(s)
    return [sorted(g, key=train_seed) for g in groups.values()]


def common_seeds(groups: list[list[dict[str, Any]]]) -> tuple[list[list[dict[str, Any]]], list[int]]:
    """Each step's records at the training seeds every step has, in seed order, and those seeds: steps are
    compared seed for seed, never a step at five seeds against a baseline at six."""
    shared = set.intersection(*({train_seed(r) for r in g} for g in groups)) if groups else set()
    return [[r for r in g if train_seed(r) in shared] for g in groups], sorted(shared)


def step_table(steps: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per step: marker RMSE, its training runs and, per real split, sim-only and aligned F1 [interval] (the
    mean over the training seeds every step has), sim-only's recovery of its gap to aligned at the first step
    and aligned's change from the first step [paired intervals]; a step's other seeds are listed as left out. A
    split whose frames differ between records is left out (another seed or frame count: not comparable), and
    so is every split when the steps share no seed."""
    import numpy as np

    from learning.loop import aligned_rows, compare_steps

    everything = grouped(steps)
    groups, shared = common_seeds(everything)
    rows = [
        {
            "step": g[0]["name"],
            "rmse": g[0]["diagnose"]["heldout_rmse"],
            "seeds": shared,
            "left_out": sorted({train_seed(r) for r in g} - set(shared)),
        }
        for g in everything
    ]
    if not shared:
        return rows
    for split in SPLITS:
        got = {v: aligned_rows(groups, split, v) for v in VARIANTS}
        if any(g is None for g in got.values()):
            continue
        episodes = got["sim-only"][0]
        if not np.array_equal(episodes, got["aligned"][0]):
            continue
        counts = {f"{k}/{v}": got[v][1][k] for k in range(len(groups)) for v in VARIANTS}
        res = compare_steps(
            counts,
            episodes,
            baseline="0/sim-only",
            target="0/aligned",
            changes_from={f"{k}/{v}": f"0/{v}" for k in range(len(groups)) for v in VARIANTS},
        )
        for k, row in enumerate(rows):
            row[split] = {v: res[f"{k}/{v}"] for v in VARIANTS}
    return rows


def _ci(r: dict[str, Any], key: str) -> str:
    lo, hi = r[f"{key}_ci"]
    return f"{r[key]:.3f} [{lo:.3f}, {hi:.3f}]"


def _signed_ci(r: dict[str, Any], key: str) -> str:
    lo, hi = r[f"{key}_ci"]
    return f"{r[key]:+.3f} [{lo:+.3f}, {hi:+.3f}]"


def markdown(rows: list[dict[str, Any]]) -> list[str]:
    """The loop table as markdown (the report's and the docs' form): F1s are means over a step's training seeds."""
    splits = [s for s in SPLITS if s != "sim" and any(s in r for r in rows)]
    head = ["step", "marker RMSE (× floor)"]
    for s in splits:
        name = LABELS.get(s, s)
        head += [f"{name}: sim-only F1", f"{name}: aligned F1", f"{name}: sim-only recovery", f"{name}: aligned change"]
    head.insert(1, "training seeds")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        h = r["rmse"]
        cells = [
            r["step"],
            (", ".join(map(str, r["seeds"])) or "none in common")
            + (f" ({', '.join(map(str, r['left_out']))} left out: not in every step)" if r.get("left_out") else ""),
            f"{h['model'] * 1e6:.1f} µm ({h['model'] / h['noise_floor']:.1f}×)",
        ]
        for s in splits:
            if s not in r:
                cells += ["n/a"] * 4
                continue
            cells += [
                _ci(r[s]["sim-only"], "f1"),
                _ci(r[s]["aligned"], "f1"),
                _ci(r[s]["sim-only"], "recovery"),
                _signed_ci(r[s]["aligned"], "change"),
            ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines
