"""The paper's orderings (Tables I-II), each tested as a paired episode-bootstrap comparison.

A claim names a split, a metric and two variants; both are scored on the same frames and resampled with the
same episode draws, so the test is paired. Effect size: the difference `better − worse` in the direction the
paper claims (for an error metric, `worse − better`), its interval, and the ratio of the two values. Verdicts:
- `>`   holds when the one-sided bootstrap p (share of draws where the claimed direction fails) is below alpha;
- `>>`  (the paper's "fails almost completely") also needs the better value at least twice the worse;
- `>=`  (the paper's "similar", "changes little": non-inferiority) holds when the interval's lower end is above
  −margin (in the metric's units);
- otherwise `fails`, or `n/a` where a side has no value (a variant without a probability head).
A claim about one variant against a whole table ("X's error the lowest", "NCF the worst") is one ordering per
other variant (`against_each`); it holds where every one of them does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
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
    paper: str = ""  # where the paper makes the claim, with its numbers


def _slug(variant: str) -> str:
    return variant.replace("-", "_")


def against_each(
    stem: str,
    claim: str,
    split: str,
    metric: str,
    variant: str,
    others: Mapping[str, str],
    best: bool = True,
    strength: Mapping[str, Literal[">>", ">", ">="]] | None = None,
    keys: Mapping[str, str] | None = None,
) -> tuple[Ordering, ...]:
    """One claim about `variant` against every other variant of a table ("X's error the lowest": X better than
    each; `best` False, "X the worst": each better than X), one ordering per other variant, its claim suffixed
    "(against V)" so the report reads the group as one line. `others`: variant -> where the paper says so;
    `strength` overrides ">" per variant, `keys` the key per variant (one already kept under another key)."""
    out = []
    for v, where in others.items():
        better, worse = (variant, v) if best else (v, variant)
        key = (keys or {}).get(v, f"{stem}_vs_{_slug(v)}")
        s = (strength or {}).get(v, ">")
        out.append(Ordering(key, f"{claim} (against {v})", split, metric, better, worse, s, where))
    return tuple(out)


#: Every ordering the paper's Tables I-II and its contact-field statistics table (appendix "Statistical
#: Analysis") claim, in the paper's form: ">" where it claims superiority (a table's ordering, the appendix's
#: p < 0.05 against Ours), ">>" where the text says a model fails almost completely, ">=" where the text says
#: no difference. On sim, "Ours" is the paper's sim-only model against ablations trained on sim alone; here
#: the ablations are trained like aligned (learning/variants.py), so aligned stands for it. T1 / T2: Tables I
#: and II (aggregate F1 / force MSE); A: the appendix's per-frame F1, force MSE and p against Ours.
ORDERINGS: tuple[Ordering, ...] = (
    # Table II, real scrapers: contact F1 (aligned the best) and force
    Ordering(
        "aligned_vs_sim_only_scraper",
        "aligned ≫ sim-only on real scrapers",
        "real_scraper",
        "f1",
        "aligned",
        "sim-only",
        ">>",
        "T2 0.534 vs 0.002; A 0.518 vs 0.002, p < 0.001; text: sim-only fails almost completely",
    ),
    Ordering(
        "aligned_vs_real_only_scraper",
        "aligned > real-only on real-scraper F1",
        "real_scraper",
        "f1",
        "aligned",
        "real-only",
        ">",
        "T2 0.534 vs 0.458; A 0.518 vs 0.445, p < 0.001",
    ),
    Ordering(
        "aligned_vs_no_tactile_scraper",
        "aligned > no-tactile on real-scraper F1",
        "real_scraper",
        "f1",
        "aligned",
        "no-tactile",
        ">",
        "T2 0.534 vs 0.411; A 0.518 vs 0.397, p < 0.001",
    ),
    Ordering(
        "sim_only_force_scraper",
        "sim-only: worse real force error than aligned (scrapers)",
        "real_scraper",
        "force_nmse",
        "aligned",
        "sim-only",
        ">",
        "T2 0.0254 vs 0.0435; A p < 0.001",
    ),
    Ordering(
        "no_tactile_force_scraper",
        "no-tactile: worse real force error than aligned (scrapers)",
        "real_scraper",
        "force_nmse",
        "aligned",
        "no-tactile",
        ">",
        "T2 0.0254 vs 0.0432; A p < 0.001; text: substantially worse force prediction",
    ),
    Ordering(
        "no_prob_force_scraper",
        "no-prob: worse force error than the focal model (real scrapers)",
        "real_scraper",
        "force_nmse",
        "aligned",
        "no-prob",
        ">",
        "T2 0.0254 vs 0.0377; A p < 0.001; text: degrades substantially on real scrapers",
    ),
    *against_each(
        "real_only_force_lowest_scraper",
        "real-only's real-scraper force error the lowest",
        "real_scraper",
        "force_nmse",
        "real-only",
        {
            "aligned": "T2 0.0221 (bold) vs 0.0254; A p = 1.000 for aligned better",
            "sim-only": "T2 0.0221 vs 0.0435",
            "no-tactile": "T2 0.0221 vs 0.0432",
            "no-prob": "T2 0.0221 vs 0.0377",
        },
    ),
    # Table II, real crayons: contact F1 (aligned the best) and force (aligned the lowest)
    Ordering(
        "aligned_vs_sim_only_crayon",
        "aligned ≫ sim-only on real crayons",
        "real_crayon",
        "f1",
        "aligned",
        "sim-only",
        ">>",
        "T2 0.657 vs 0.008; A 0.524 vs 0.005, p < 0.001; text: sim-only fails almost completely",
    ),
    Ordering(
        "aligned_vs_real_only_crayon",
        "aligned > real-only on real crayons",
        "real_crayon",
        "f1",
        "aligned",
        "real-only",
        ">",
        "T2 0.657 vs 0.614; A 0.524 vs 0.485, p < 0.001",
    ),
    Ordering(
        "aligned_vs_no_tactile_crayon",
        "aligned > no-tactile on real-crayon F1",
        "real_crayon",
        "f1",
        "aligned",
        "no-tactile",
        ">",
        "T2 0.657 vs 0.552; A 0.524 vs 0.423, p < 0.001",
    ),
    *against_each(
        "aligned_force_lowest_crayon",
        "aligned's real-crayon force error the lowest",
        "real_crayon",
        "force_nmse",
        "aligned",
        {
            "sim-only": "T2 0.0085 (bold) vs 0.0284; A p < 0.001",
            "real-only": "T2 0.0085 vs 0.0106; A p = 0.003",
            "no-tactile": "T2 0.0085 vs 0.0115; A p = 0.004",
            "no-prob": "T2 0.0085 vs 0.0089; A p = 0.308; text: changes little on crayons (no difference)",
        },
        strength={"no-prob": ">="},
        keys={"no-tactile": "no_tactile_force_crayon"},
    ),
    # Table I, sim: contact F1 (the paper's model the best), force, and NCF the worst on F1
    Ordering(
        "focal_vs_bce_sim",
        "focal > BCE on sim F1",
        "sim",
        "f1",
        "aligned",
        "bce",
        ">",
        "T1 0.587 vs 0.123; A 0.462 vs 0.022, p < 0.001",
    ),
    Ordering(
        "cloud_vs_2d_sim",
        "point-cloud tactile > the 2-D encoder on sim F1",
        "sim",
        "f1",
        "aligned",
        "tactile-2d",
        ">",
        "T1 0.587 vs 0.531; A 0.462 vs 0.303, p < 0.001",
    ),
    Ordering(
        "ours_vs_no_tactile_sim",
        "the paper's model > no-tactile on sim F1",
        "sim",
        "f1",
        "aligned",
        "no-tactile",
        ">",
        "T1 0.587 vs 0.539; A 0.462 vs 0.322, p < 0.001",
    ),
    Ordering(
        "no_prob_force_sim",
        "no-prob: worse force error than the focal model (sim)",
        "sim",
        "force_nmse",
        "aligned",
        "no-prob",
        ">",
        "T1 0.0147 vs 0.0158; A p < 0.001; text: removing the contact probability head increases Force MSE",
    ),
    Ordering(
        "cloud_vs_2d_force_sim",
        "point-cloud tactile: lower sim force error than the 2-D encoder",
        "sim",
        "force_nmse",
        "aligned",
        "tactile-2d",
        ">",
        "T1 0.0147 vs 0.0147; A 0.0147 vs 0.0147, p = 0.011 (the text: similar for several models)",
    ),
    Ordering(
        "force_similar_no_tactile_sim",
        "sim force error similar: the paper's model ≥ no-tactile",
        "sim",
        "force_nmse",
        "aligned",
        "no-tactile",
        ">=",
        "T1 0.0147 vs 0.0146; A p = 1.000; text: the Force MSE values are similar for several models",
    ),
    Ordering(
        "force_similar_bce_sim",
        "sim force error similar: the paper's model ≥ BCE",
        "sim",
        "force_nmse",
        "aligned",
        "bce",
        ">=",
        "T1 0.0147 vs 0.0146 (bold); A p = 1.000; text: the Force MSE values are similar for several models",
    ),
    *against_each(
        "ncf_worst_sim",
        "NCF worst on sim F1",
        "sim",
        "f1",
        "ncf",
        dict.fromkeys(
            ("aligned", "sim-only", "no-tactile", "bce", "tactile-2d"),
            "T1 NCF 0.043, the lowest; text: NCF performs poorly",
        ),
        best=False,
    ),
)


def _runs(s: FrameScores | Sequence[FrameScores]) -> tuple[FrameScores, ...]:
    return (s,) if isinstance(s, FrameScores) else tuple(s)


def judge_ordering(
    o: Ordering,
    scores: Mapping[str, FrameScores | Sequence[FrameScores]],
    episode: np.ndarray,
    draws: int,
    rng: np.random.Generator,
    level: float = 0.95,
    alpha: float = 0.05,
    margin: float = 0.05,
    seeds: Mapping[str, Sequence[int]] | None = None,
) -> dict[str, Any]:
    """One ordering on one split's scores: values, the signed effect, its interval, p, ratio and the verdict.

    A variant given as several training runs (one FrameScores per training seed, the same frames in the same
    order) is valued at the mean over its runs of the metric, and each bootstrap draw resamples its runs with
    replacement on top of the episodes, so the interval and p carry the training's spread as well as the
    episodes' (as learning/loop.py `compare_steps`). Both sides share the episode draws; where their seed lists
    are the same (`seeds`: variant -> its runs' training seeds; by default the runs' positions) they share the
    seed picks too, paired by seed as by episode. One run per side draws nothing more: today's figures."""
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
    runs = {v: _runs(scores[v]) for v in (o.better, o.worse)}
    for v, rs in runs.items():
        if not rs or any(len(r.tp) != len(episode) for r in rs):
            raise ValueError(
                f"{o.key}: {v}: expected every run scored on the {len(episode)} frames of `episode`, "
                f"found {[len(r.tp) for r in rs]}"
            )
    sign = -1.0 if o.metric in LOWER_IS_BETTER else 1.0
    b, w = (float(np.mean([point_estimates(r)[o.metric] for r in runs[v]])) for v in (o.better, o.worse))
    if not (math.isfinite(b) and math.isfinite(w)):
        return {**row, "better_value": b, "worse_value": w, "verdict": "n/a"}
    weights = unit_weights(episode, draws, rng)
    order = {v: tuple((seeds or {}).get(v, range(len(runs[v])))) for v in runs}
    picks: dict[tuple[int, ...], np.ndarray] = {}
    boot: dict[str, np.ndarray] = {}
    for v, rs in runs.items():
        per_run = np.stack([weighted_metrics(r, weights)[o.metric] for r in rs])  # (runs, draws)
        if len(rs) > 1:
            if len(order[v]) != len(rs):
                raise ValueError(f"{o.key}: seeds[{v!r}]: expected {len(rs)} seeds, found {len(order[v])}")
            # the same seed list draws the same seeds: a seed's runs of both variants stay together
            if order[v] not in picks:
                picks[order[v]] = rng.integers(0, len(rs), size=(len(rs), draws))
            per_run = np.take_along_axis(per_run, picks[order[v]], axis=0)
        boot[v] = per_run.mean(axis=0)
    d = sign * (boot[o.better] - boot[o.worse])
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
        "runs": min(len(r) for r in runs.values()),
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
