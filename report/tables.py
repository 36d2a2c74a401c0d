"""The evaluate stage's markdown: one table per split and the notes naming each variant's f1_cal threshold; the
semantic field's mIoU table and the crayon-side table.

`eval_table` gives value [interval] per metric, then the paired differences to the reference with their
interval and p; whatever is not finite (a metric with nothing to score, a model without a probability
head) reads "n/a".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

NA = "n/a"


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def fmt_number(x: float | None, sign: bool = False) -> str:
    """Three decimals, or three significant digits below 0.01 (force MSEs in N^2 are ~1e-4), a sign
    when asked; n/a when missing or not finite."""
    if not _finite(x):
        return NA
    small = x != 0 and abs(x) < 0.01
    return f"{x:{'+' if sign else ''}.{'3g' if small else '3f'}}"


def fmt_interval(value: float | None, lo: float | None, hi: float | None, sign: bool = False) -> str:
    """value [lo, hi]; n/a when the value is."""
    if not _finite(value):
        return NA
    return f"{fmt_number(value, sign)} [{fmt_number(lo, sign)}, {fmt_number(hi, sign)}]"


def fmt_p(p: float | None, draws: int) -> str:
    """p = 0.123; a p of 0 (no draw crossed zero) is below the bootstrap's resolution: p < 1 / draws."""
    if not _finite(p):
        return f"p {NA}"
    return f"p < {1 / draws:.2g}" if p == 0 else f"p = {p:.3f}"


#: marks a variant whose f1_cal fell back to 0.5 (no calibrated threshold in its config.json)
FALLBACK_MARK = "†"


def threshold_notes(
    thresholds: Mapping[str, tuple[float | None, bool]], chosen: Mapping[str, Sequence[float]] | None = None
) -> tuple[str, dict[str, str], list[str]]:
    """From {variant: (f1_cal threshold or None, calibrated)}: the header line naming each variant's threshold,
    the row labels that mark a fallback to 0.5 (for `eval_table`), and the footnotes explaining the marks.
    `chosen`: {variant: the thresholds its members chose}, shown beside a 0.5 that holds them folded."""

    def entry(v: str, t: float | None, calibrated: bool) -> str:
        if t is None:
            return f"{v} {NA} (no probability head)"
        picked = (chosen or {}).get(v, ())
        folded = (
            f" (folded: {', '.join(fmt_number(c) for c in picked)} chosen)"
            if calibrated and t == 0.5 and picked
            else ""
        )
        return f"{v} {fmt_number(t)}" + ("" if calibrated else f" {FALLBACK_MARK}") + folded

    header = (
        "Decision threshold of f1_cal per variant: " + ", ".join(entry(v, *tc) for v, tc in thresholds.items()) + "."
    )
    fallback = [v for v, (t, calibrated) in thresholds.items() if t is not None and not calibrated]
    no_head = [v for v, (t, _) in thresholds.items() if t is None]
    notes = []
    if fallback:
        notes.append(
            f"{FALLBACK_MARK} no `threshold` in the model's config.json (a model trained before"
            " calibration): f1_cal at the fallback 0.5, the same as f1."
        )
    if no_head:
        notes.append(f"{NA} for {', '.join(no_head)}: no probability head is trained, so no F1 is scored.")
    return header, {v: f"{v} {FALLBACK_MARK}" for v in fallback}, notes


def eval_table(
    title: str,
    results: Mapping[str, Mapping[str, Mapping[str, float]]],
    metrics: Sequence[str],
    reference: str,
    draws: int,
    labels: Mapping[str, str] | None = None,
    notes: Sequence[str] = (),
) -> list[str]:
    """Markdown lines of one split: a heading, a table of value [interval] per variant and metric, a table of
    the paired comparison of every other variant to `reference` (column "Δ METRIC vs REF [interval], p":
    variant − reference, its interval over the same draws, the two-sided p), then the notes as footnotes.
    `results` is `learning.evaluation.compare`'s; `labels` renames a variant's row (e.g. a footnote mark)."""
    labels = labels or {}
    sep = "|---" * (len(metrics) + 1) + "|"
    rows = [f"### {title}", "", "| variant | " + " | ".join(metrics) + " |", sep]
    for v, m in results.items():
        cells = [fmt_interval(m[k]["value"], m[k]["lo"], m[k]["hi"]) for k in metrics]
        rows.append(f"| {labels.get(v, v)} | " + " | ".join(cells) + " |")
    others = [v for v in results if v != reference]
    if reference in results and others:
        rows += [
            "",
            f"Paired against `{reference}` (the same bootstrap draws): Δ = variant − {reference} [interval],"
            " two-sided p.",
            "",
            "| variant | " + " | ".join(f"Δ {k} vs {reference} [interval], p" for k in metrics) + " |",
            sep,
        ]
        for v in others:
            m = results[v]
            cells = [
                NA
                if not _finite(m[k]["diff"])
                else f"{fmt_interval(m[k]['diff'], m[k]['diff_lo'], m[k]['diff_hi'], sign=True)} "
                f"({fmt_p(m[k]['p'], draws)})"
                for k in metrics
            ]
            rows.append(f"| {labels.get(v, v)} | " + " | ".join(cells) + " |")
    for note in notes:
        rows += ["", note]
    return rows + [""]


def orderings_table(
    results: Sequence[Mapping[str, Any]], draws: int, title: str = "The paper's orderings (paired over episodes)"
) -> list[str]:
    """Markdown lines of `learning.orderings.judge_ordering` results: one row per ordering, with its verdict."""
    rows = [
        f"### {title}",
        "",
        f"Effect: better − worse in the claimed direction (for force nMSE: worse − better) [{draws}-draw bootstrap "
        "interval], one-sided p; ≫ also needs the better value at least twice the worse; ≥ is non-inferiority "
        "(the interval's lower end above −0.05).",
        "",
        "| claim | split | metric | better | worse | effect [interval] | p | verdict |",
        "|---" * 8 + "|",
    ]
    for r in results:
        if r["verdict"] == "n/a":
            rows.append(f"| {r['claim']} | {r['split']} | {r['metric']} | n/a | n/a | n/a | n/a | n/a |")
            continue
        rows.append(
            f"| {r['claim']} | {r['split']} | {r['metric']} | {r['better']} {r['better_value']:.3f} | "
            f"{r['worse']} {r['worse_value']:.3f} | "
            f"{fmt_interval(r['effect'], r['effect_lo'], r['effect_hi'], sign=True)} | {fmt_p(r['p'], draws)} | "
            f"{r['verdict']} |"
        )
    return rows + [""]


NEAR_SURFACE_HEADING = "Near-surface frames: where the rig's geometry cannot decide"


def near_surface_table(
    metrics: Mapping[str, float | None],
    splits: Sequence[str],
    subsets: Sequence[str],
    variants: Sequence[str],
    contrast: tuple[str, str],
    draws: int,
) -> list[str]:
    """Markdown lines: per split and subset (evaluate's `{split}.{subset}.*` metrics.json keys) its frames and
    episodes, the truth's contact (points, and frames with any), each variant's F1, and `better − worse` of
    `contrast` with its interval and paired p — the stored comparison is worse − better, so it is negated here."""
    better, worse = contrast
    band = metrics.get("near_surface.band")
    band_text = f"{1000 * band:g} mm" if _finite(band) else NA
    rows = [
        f"### {NEAR_SURFACE_HEADING}",
        "",
        f"A frame is near-surface when the lowest observed tool point, in its recorded pose, is within {band_text} of"
        " the surface as the rig measures it (real: the recorded table; sim: the true environment), above or"
        " below: a tool hovering or lightly touching, where only touch can tell. The far frames are the rest,"
        " where the geometry decides. F1 at c >= 0.5 against the truth the orderings use (real: the world's"
        " oracle where it has one); base rate: the truth's share of contact points; contact frames: the share of"
        " frames with any. Intervals and p: the episode bootstrap, paired.",
        "",
        "| split | subset | frames (episodes) | base rate | contact frames | "
        + " | ".join(f"{v} F1" for v in variants)
        + f" | {better} − {worse} F1 [interval], p |",
        "|---" * (6 + len(variants)) + "|",
    ]
    for split in splits:
        suffix = "_oracle" if f"{split}.{subsets[0]}.base_rate_oracle" in metrics else ""
        for subset in subsets:
            key = f"{split}.{subset}"
            if f"{key}.frames" not in metrics:
                continue
            frames, episodes = metrics[f"{key}.frames"], metrics.get(f"{key}.episodes")
            cells = [fmt_number(metrics.get(f"{key}.{v}.f1{suffix}")) for v in variants]
            c = f"{key}.{worse}.f1{suffix}"
            diff, lo, hi = (metrics.get(f"{c}.{e}") for e in ("diff", "diff_lo", "diff_hi"))
            p = fmt_p(metrics.get(f"{c}.p"), draws)
            touch = fmt_interval(_neg(diff), _neg(hi), _neg(lo), sign=True)
            contrast_cell = NA if not _finite(diff) else f"{touch} ({p})"
            rates = [fmt_number(metrics.get(f"{key}.{r}{suffix}")) for r in ("base_rate", "contact_frames")]
            rows.append(
                f"| {split} | {subset.replace('_', '-')} | {int(frames or 0)} ({int(episodes or 0)}) | "
                + " | ".join([*rates, *cells, contrast_cell])
                + " |"
            )
    return rows + [""]


def _neg(x: float | None) -> float | None:
    return 0.0 - x if _finite(x) else None  # 0.0 - x: a zero difference stays +0, not -0


#: the semantic stage's scored sets: metrics key -> row label
SEMANTIC_SETS = {"sim_held_out": "held-out sim tools", "measured": "measured tools"}
_NOT_CATEGORIES = {"miou", "tools", "available"}


def semantic_table(metrics: Mapping[str, Mapping[str, object]]) -> list[str]:
    """Markdown lines: the semantic field's IoU per category and part, each category's mIoU and the mean mIoU,
    one column per scored set of the semantic stage's metrics.json (n/a where it has none)."""
    sets = {k: v for k, v in SEMANTIC_SETS.items() if k in metrics}
    header = ["category", "part"] + [f"{label} ({metrics[k].get('tools', '?')})" for k, label in sets.items()]
    rows = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]

    def line(category: str, part: str, get: Callable[[Mapping[str, object]], object]) -> str:
        cells = [fmt_number(_float(get(metrics[k]))) for k in sets]
        return f"| {category} | {part} | " + " | ".join(cells) + " |"

    rows.append(line("all", "**mIoU**", lambda m: m.get("miou")))
    first = metrics[next(iter(sets))] if sets else {}
    for category in (c for c in first if c not in _NOT_CATEGORIES):
        rows.append(line(category, "**mIoU**", lambda m, c=category: _entry(m, c).get("miou")))
        parts = [p for p in _entry(first, category) if p != "miou"]
        rows += [line(category, part, lambda m, c=category, p=part: _entry(m, c).get(p)) for part in parts]
    return rows + [""]


def _entry(m: Mapping[str, object], key: str) -> Mapping[str, object]:
    v = m.get(key)
    return v if isinstance(v, Mapping) else {}


def _float(x: object) -> float | None:
    return float(x) if isinstance(x, int | float) else None


#: the crayon-side stage's splits: metrics key -> row label
CRAYON_SPLITS = {
    "seen": "held-out crayons (seen tip shapes)",
    "sharp": "unseen tips: sharp (a pencil's)",
    "blunt": "unseen tips: blunt (a worn crayon's)",
    "unseen": "unseen tips, both",
}


def fmt_rate(r: Mapping[str, float]) -> str:
    """correct/trials as a percentage with its interval: 95.0 % [76.4, 99.1]."""
    return f"{100 * r['accuracy']:.1f} % [{100 * r['ci_lo']:.1f}, {100 * r['ci_hi']:.1f}]"


def crayon_side_table(metrics: Mapping[str, Any]) -> list[str]:
    """Markdown lines: directional accuracy of both policies per split with 95 % Wilson intervals, Fisher's
    two-sided p between them, and the semantic field's own rule (the stage's metrics.json)."""
    rows = [
        "| split | trials | with semantic field | baseline (contact field + XYZ) | Fisher p | the field's rule |",
        "|---|---|---|---|---|---|",
    ]
    for key, label in CRAYON_SPLITS.items():
        if key not in metrics:
            continue
        s = metrics[key]
        rows.append(
            f"| {label} | {s['trials']} | {fmt_rate(s['semantic'])} | {fmt_rate(s['baseline'])} | "
            f"{s['fisher_p']:.3f} | {fmt_rate(s['field_rule'])} |"
        )
    return rows + [""]
