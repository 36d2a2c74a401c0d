"""The paper's orderings (Tables I-II), each tested as a paired episode-bootstrap comparison.

A claim names a split, a metric and two variants; both are scored on the same frames and resampled with the
same episode draws, so the test is paired. Effect size: the difference `better − worse` in the direction the
paper claims (for an error metric, `worse − better`), its interval, and the ratio of the two values. Verdicts:
- `>`   holds when the one-sided bootstrap p (share of draws where the claimed direction fails) is below alpha;
- `>>`  (the paper's "fails almost completely") also needs the better value at least twice the worse;
- `>=`  (non-inferiority) holds when the interval's lower end is above −margin;
- otherwise `fails`, or `n/a` where a side has no value (a variant without a probability head).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from learning.evaluation import FrameScores, point_estimates, weighted_metrics
from physics.stats import percentile_interval, unit_weights

LOWER_IS_BETTER = frozenset({"force_mse", "force_nmse"})


@dataclass(frozen=True)
class Ordering:
    key: str  # stable id: the metrics.json keys are orderings.KEY.*
    claim: str  # the paper's words
    split: str  # a learning split name: sim, real_scraper, real_crayon
    metric: str
    better: str
    worse: str
    strength: Literal[">>", ">", ">="]


ORDERINGS: tuple[Ordering, ...] = (
    Ordering(
        "aligned_vs_sim_only_scraper",
        "aligned ≫ sim-only on real scrapers",
        "real_scraper",
        "f1",
        "aligned",
        "sim-only",
        ">>",
    ),
    Ordering(
        "aligned_vs_sim_only_crayon",
        "aligned ≫ sim-only on real crayons",
        "real_crayon",
        "f1",
        "aligned",
        "sim-only",
        ">>",
    ),
    Ordering(
        "aligned_vs_real_only_crayon",
        "aligned > real-only on real crayons",
        "real_crayon",
        "f1",
        "aligned",
        "real-only",
        ">",
    ),
    Ordering("focal_vs_bce_sim", "focal > BCE on sim F1", "sim", "f1", "aligned", "bce", ">"),
    Ordering(
        "no_tactile_force_scraper",
        "no-tactile: worse real force error than aligned (scrapers)",
        "real_scraper",
        "force_nmse",
        "aligned",
        "no-tactile",
        ">",
    ),
    Ordering(
        "no_tactile_force_crayon",
        "no-tactile: worse real force error than aligned (crayons)",
        "real_crayon",
        "force_nmse",
        "aligned",
        "no-tactile",
        ">",
    ),
    Ordering(
        "no_prob_force_scraper",
        "no-prob: worse force error than the focal model (real scrapers)",
        "real_scraper",
        "force_nmse",
        "aligned",
        "no-prob",
        ">",
    ),
    Ordering(
        "no_prob_force_sim",
        "no-prob: worse force error than the focal model (sim)",
        "sim",
        "force_nmse",
        "aligned",
        "no-prob",
        ">",
    ),
    Ordering(
        "cloud_vs_2d_sim", "point-cloud tactile ≥ the 2-D encoder on sim F1", "sim", "f1", "aligned", "tactile-2d", ">="
    ),
    *(
        Ordering(
            f"ncf_worst_sim_vs_{v.replace('-', '_')}", f"NCF worst on sim F1 (against {v})", "sim", "f1", v, "ncf", ">"
        )
        for v in ("aligned", "sim-only", "no-tactile", "bce", "tactile-2d")
    ),
)


def judge_ordering(
    o: Ordering,
    scores: Mapping[str, FrameScores],
    episode: np.ndarray,
    draws: int,
    rng: np.random.Generator,
    level: float = 0.95,
    alpha: float = 0.05,
    margin: float = 0.05,
) -> dict[str, Any]:
    """One ordering on one split's scores: values, the signed effect, its interval, p, ratio and the verdict."""
    row: dict[str, Any] = {
        "key": o.key,
        "claim": o.claim,
        "split": o.split,
        "metric": o.metric,
        "better": o.better,
        "worse": o.worse,
        "strength": o.strength,
    }
    if o.better not in scores or o.worse not in scores:
        return {**row, "verdict": "n/a"}
    sign = -1.0 if o.metric in LOWER_IS_BETTER else 1.0
    b, w = (point_estimates(scores[v])[o.metric] for v in (o.better, o.worse))
    if not (math.isfinite(b) and math.isfinite(w)):
        return {**row, "better_value": b, "worse_value": w, "verdict": "n/a"}
    weights = unit_weights(episode, draws, rng)
    d = sign * (
        weighted_metrics(scores[o.better], weights)[o.metric] - weighted_metrics(scores[o.worse], weights)[o.metric]
    )
    d = d[np.isfinite(d)]
    lo, hi = percentile_interval(d, level)
    p = float(np.mean(d <= 0)) if d.size else float("nan")
    effect = sign * (b - w)
    good, bad = (b, w) if sign > 0 else (w, b)  # for "twice": the larger-is-better pair
    ratio = good / bad if bad > 0 else float("inf")
    if o.strength == ">=":
        holds = math.isfinite(lo) and lo > -margin
    else:
        holds = math.isfinite(p) and p < alpha and (o.strength == ">" or ratio >= 2.0)
    return {
        **row,
        "better_value": b,
        "worse_value": w,
        "effect": effect,
        "effect_lo": lo,
        "effect_hi": hi,
        "p": p,
        "ratio": ratio,
        "verdict": "holds" if holds else "fails",
    }


@dataclass(frozen=True)
class PaperCell:
    """One variant's row of a paper table: aggregate F1 and force MSE (N², on the paper's rig); None where the paper
    prints N/A (no probability head: no F1; NCF: no force)."""

    f1: float | None
    force_mse: float | None


#: The paper's Table I (sim, "Ours" is its sim-only model) and Table II (real scrapers, real crayons), by this
#: pipeline's variant names; a variant a table does not list is absent (the paper did not report it there).
PAPER_TABLES: dict[str, dict[str, PaperCell]] = {
    "sim": {
        "sim-only": PaperCell(0.587, 0.0147),
        "no-tactile": PaperCell(0.539, 0.0146),
        "tactile-2d": PaperCell(0.531, 0.0147),
        "bce": PaperCell(0.123, 0.0146),
        "no-prob": PaperCell(None, 0.0158),
        "ncf": PaperCell(0.043, None),
    },
    "real_scraper": {
        "aligned": PaperCell(0.534, 0.0254),
        "sim-only": PaperCell(0.002, 0.0435),
        "real-only": PaperCell(0.458, 0.0221),
        "no-tactile": PaperCell(0.411, 0.0432),
        "no-prob": PaperCell(None, 0.0377),
    },
    "real_crayon": {
        "aligned": PaperCell(0.657, 0.0085),
        "sim-only": PaperCell(0.008, 0.0284),
        "real-only": PaperCell(0.614, 0.0106),
        "no-tactile": PaperCell(0.552, 0.0115),
        "no-prob": PaperCell(None, 0.0089),
    },
}
