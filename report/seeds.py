"""The benchmark's tables over training seeds (`scf seeds report`): per split every variant's F1 and force nMSE
as mean ± SD over the seeds with their range, and the paper's orderings judged over seeds × episodes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from report.tables import fmt_number, orderings_table

#: the marker comments between which `scf seeds report` writes its section of a markdown file
BEGIN = "<!-- scf seeds report: begin (generated; do not edit by hand) -->"
END = "<!-- scf seeds report: end -->"

TITLES = {
    "sim": "Table I · sim — held-out sim tools",
    "real_scraper": "Table II · real_scraper — seen class",
    "real_crayon": "Table II · real_crayon — the class unseen in real training",
}
TRUTHS = {"oracle": "against the world's oracle", "labels": "against the labels"}


def fmt_spread(s: Mapping[str, float]) -> str:
    """mean ± SD [min, max]; n/a where a run has no value."""
    if fmt_number(s["mean"]) == "n/a":
        return "n/a"
    return f"{fmt_number(s['mean'])} ± {fmt_number(s['sd'])} [{fmt_number(s['min'])}, {fmt_number(s['max'])}]"


def seeds_markdown(
    summary: Mapping[str, Mapping[str, Mapping[str, Mapping[str, float]]]],
    truths: Mapping[str, str],
    results: Sequence[Mapping[str, Any]],
    seeds: Sequence[int],
    commit: str,
    params: str,
    draws: int,
    level: float,
    near_surface: Sequence[Mapping[str, Any]] = (),
) -> list[str]:
    """The generated section's lines: its provenance, one table per split, the orderings and their count, and the
    near-surface contrasts where the runs carry the cut."""
    judged = [r for r in results if r["verdict"] != "n/a"]
    holding = sum(r["verdict"] == "holds" for r in judged)
    lines = [
        f"Written by `scf seeds report` from {len(seeds)} training seeds ({', '.join(map(str, seeds))}) at commit "
        f"`{commit}`, params `{params}`.",
        "",
        "Each cell: the mean ± SD over the training seeds (n − 1) [the seeds' range: min, max] of the run's value "
        "on the split's frames (the same frames in every run). f1 is at the paper's c ≥ 0.5, f1_cal at the "
        "model's calibrated threshold (chosen on its calibration episodes).",
        "",
    ]
    for split, variants in summary.items():
        lines += [
            f"#### {TITLES.get(split, split)} ({TRUTHS.get(truths[split], truths[split])})",
            "",
            "| variant | f1 | f1_cal | force_nmse | seeds |",
            "|---|---|---|---|---|",
        ]
        for v, m in variants.items():
            cells = " | ".join(fmt_spread(m[k]) for k in ("f1", "f1_cal", "force_nmse"))
            lines.append(f"| {v} | {cells} | {int(m['f1']['n'])} |")
        lines.append("")
    lines += orderings_table(results, draws, title="The paper's orderings (paired over training seeds and episodes)")
    lines += [
        f"Each of the {draws} draws resamples the training seeds with replacement (the same seeds for both sides) "
        f"and the episodes (the same episodes for both sides): the {level:.0%} interval and the one-sided p carry "
        "the training's spread as well as the episodes'. The value of a side is its mean over the seeds.",
        "",
        f"**{holding} of the {len(judged)} orderings judged hold** over seeds × episodes (> and ≫: one-sided "
        f"p < 0.05; ≥: the interval's lower end above −0.05); {len(results) - len(judged)} n/a.",
        "",
    ]
    if near_surface:
        lines += orderings_table(
            near_surface, draws, title="Where only touch can tell: the near-surface frames (seeds × episodes)"
        )
        lines += [
            "The frames whose clearance as the rig records it lies within evaluate.near_surface_band of the "
            "measured surface (learning/near_surface.py), scored against the world's oracle, which labels contact "
            "only where the tool touches (docs/decisions.md #54).",
            "",
        ]
    return lines


def replace_section(text: str, lines: Sequence[str], where: str) -> str:
    """`text` with the lines between its BEGIN and END markers replaced; ValueError where they are not once each."""
    if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
        raise ValueError(
            f"{where}: expected the markers {BEGIN!r} and {END!r} once each, in that order, found "
            f"{text.count(BEGIN)} and {text.count(END)}"
        )
    head, rest = text.split(BEGIN)
    _, tail = rest.split(END)
    return head + BEGIN + "\n" + "\n".join(lines) + "\n" + END + tail
