"""The policy half in the report: the paper's Tables III–V (scraping, crayon drawing, peeling) from the rollout
stage's metrics.json, the demos' expert line from demos.json, and per task one rollout from trials.json.

Rows are only what the rollout ran (a policy absent from metrics.json has no row, a task absent from it says "not
run"), in a fixed order: scfields, the other trained variants as the rollout lists them, then the expert (the
upper bound, privileged state) and blind (the demos' mean actions whatever it sees). Success rates carry their
Wilson 95 % intervals and continuous metrics their bootstrap intervals, as the rollout wrote them; the McNemar p is
the rollout's own, against the policy its keys name (scfields, or the first trained variant without it, on every
task; the expert where a task's rollout trained none). docs/policy.md.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import plotly.graph_objects as go

from learning.policy.frames import FRAME_POLICIES, frame_arrays
from report.figures import rollout_figure
from report.html import markdown_to_html, report_figure

TASKS = ("scrape", "draw", "peel")
SPLITS = ("seen", "unseen")
#: the rows after the trained variants: the upper bound and the baseline that ignores its observation
REFERENCE_ROWS = ("expert", "blind")
#: the two policies a task's rollout figure sets side by side (the paper's comparison): the ones the rollout
#: records clouds of
FIGURE_PAIR = FRAME_POLICIES


@dataclass(frozen=True)
class Column:
    """One metric of a task's table: its heading, its key in a split's metrics and how it is written
    ("sr": scraping's flat sr / sr_lo / sr_hi; "rate": {rate, lo, hi}; "mean": {mean, lo, hi} × scale;
    "value": a bare number)."""

    heading: str
    key: str
    kind: str
    scale: float = 1.0
    unit: str = ""


@dataclass(frozen=True)
class TaskTable:
    heading: str
    paper: str  # the paper's table it stands beside
    columns: tuple[Column, ...]


TABLES = {
    "scrape": TaskTable(
        "Table III: scraping",
        "Table III",
        (Column("SR", "sr", "sr"), Column("Eff", "eff", "value"), Column("Eff Norm", "eff_norm", "value")),
    ),
    "draw": TaskTable(
        "Table IV: crayon drawing",
        "Table IV",
        (
            Column("consistency", "consistency", "mean"),
            Column("snaps", "snap", "rate"),
            Column("success", "success", "rate"),
        ),
    ),
    "peel": TaskTable(
        "Table V: peeling",
        "Table V",
        (
            Column("contact %", "contact", "rate"),
            Column("cut-in %", "cut_in", "rate"),
            Column("avg. peel length", "peel_length", "mean", 100.0, " cm"),
        ),
    ),
}

TASK_NAMES = {"scrape": "scraping", "draw": "crayon drawing", "peel": "peeling"}


def row_order(policies: Sequence[str]) -> list[str]:
    """scfields first, the other trained variants in the rollout's order, then the expert and blind."""
    trained = [p for p in policies if p not in REFERENCE_ROWS]
    trained.sort(key=lambda p: p != "scfields")  # stable: the rest keep the rollout's order
    return [*trained, *(p for p in REFERENCE_ROWS if p in policies)]


def _count(rate: float, n: int) -> str:
    return f"{round(rate * n)} / {n}"


def cell(split: Mapping[str, Any], col: Column) -> str:
    """One metric of one split, with its interval; "—" for a split without trials."""
    n = int(split["trials"])
    if n == 0:
        return "—"
    if col.kind == "sr":
        return f"{_count(split['sr'], n)} ({split['sr_lo']:.2f}–{split['sr_hi']:.2f})"
    v = split[col.key]
    if col.kind == "rate":
        return f"{_count(v['rate'], n)} ({v['lo']:.2f}–{v['hi']:.2f})"
    if col.kind == "mean":
        s = col.scale
        return f"{v['mean'] * s:.2f}{col.unit} ({v['lo'] * s:.2f}–{v['hi'] * s:.2f})"
    return f"{float(v) * col.scale:.2f}{col.unit}"


def reference_of(metrics: Mapping[str, Any]) -> str | None:
    """The policy the rollout's McNemar p compares against (its `p_vs_<name>` keys), None when no row has one."""
    for splits in metrics.values():
        for key in splits.get("all", {}):
            if key.startswith("p_vs_"):
                return key.removeprefix("p_vs_")
    return None


def _p(split: Mapping[str, Any], reference: str) -> str:
    p = split.get(f"p_vs_{reference}")
    return "—" if p is None or not split["trials"] else f"{p:.3g}"


def task_table(task: str, metrics: Mapping[str, Any]) -> list[str]:
    """The task's table as markdown lines: per policy each column on the seen and the unseen split, the McNemar
    p against the rollout's reference on each split and on all trials."""
    spec = TABLES[task]
    ref = reference_of(metrics)
    header = ["policy", *(f"{c.heading} {s}" for c in spec.columns for s in SPLITS)]
    if ref is not None:
        header.append(f"McNemar p vs {ref} (seen · unseen · all)")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name in row_order(list(metrics)):
        m = metrics[name]
        cells = [name, *(cell(m[s], c) for c in spec.columns for s in SPLITS)]
        if ref is not None:
            cells.append(" · ".join(_p(m[s], ref) for s in (*SPLITS, "all")))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def demos_line(task: str, demos: Mapping[str, Any]) -> str:
    """The expert's demonstrations of the task (demos.json): its success with the Wilson interval."""
    d = demos.get(task)
    if d is None:
        return ""
    n = int(d["trials"])
    if task == "scrape":
        ok = f"{_count(d['sr'], n)} (Wilson 95 % {d['sr_lo']:.2f}–{d['sr_hi']:.2f})"
    else:
        s = d["success"]
        ok = f"{_count(s['rate'], n)} (Wilson 95 % {s['lo']:.2f}–{s['hi']:.2f})"
    return f"The expert's demonstrations (demos.json): {ok} succeeded, {int(d['slipped'])} slipped."


def pick_trial(trials: Mapping[str, Sequence[Mapping[str, Any]]], pair: tuple[str, str]) -> int:
    """The trial the figure shows: the first unseen one on which the two policies differ in success, else the
    first on which they differ, else the first unseen, else the first (trials are paired: index k is the same
    initial state for every policy)."""
    a, b = trials[pair[0]], trials[pair[1]]
    n = len(a)
    differ = [k for k in range(n) if a[k]["success"] != b[k]["success"]]
    unseen = [k for k in range(n) if a[k]["split"] == "unseen"]
    for choice in ([k for k in differ if k in unseen], differ, unseen):
        if choice:
            return choice[0]
    return 0


def figure_pair(policies: Sequence[str]) -> tuple[str, str] | None:
    """scfields beside vision-only; where the rollout lacks either of them, the expert beside blind."""
    for pair in (FIGURE_PAIR, REFERENCE_ROWS):
        if all(p in policies for p in pair):
            return pair
    return None


def rollout_section(task: str, trials: Mapping[str, Sequence[Mapping[str, Any]]]) -> tuple[str, str] | None:
    """The task's rollout figure (heading, HTML) from trials.json, None when it has no pair of policies to show."""
    pair = figure_pair(list(trials))
    if pair is None or not trials[pair[0]]:
        return None
    k = pick_trial(trials, pair)
    rows = {p: trials[p][k] for p in (*pair, "expert") if p in trials}
    if any("trace" not in r for r in rows.values()):
        return (
            f"A {TASK_NAMES[task]} rollout",
            "<p>trials.json records no traces (written before the rollout recorded them): "
            "<code>dvc repro rollout</code> records them.</p>",
        )
    r0 = rows[pair[0]]
    verdict = "; ".join(f"{p}: {'success' if r['success'] else 'failure'}" for p, r in rows.items())
    title = (
        f"{TASK_NAMES[task]}, trial {k} ({r0['split']} tool {r0['tool']}, table at {r0['table_z'] * 100:.2f} cm): "
        f"{verdict}"
    )
    frames = {p: [frame_arrays(f) for f in r["frames"]] for p, r in rows.items() if r.get("frames")}
    fig: go.Figure = rollout_figure(task, {p: r["trace"] for p, r in rows.items()}, title=title, frames=frames)
    trained = [p for p in trials if p not in REFERENCE_ROWS]
    missing = (
        "no policy was trained on it" if not trained else f"of {', '.join(FIGURE_PAIR)} it ran {', '.join(trained)}"
    )
    if pair != FIGURE_PAIR:
        note = f"<p>The expert beside blind: {missing}.</p>"
    elif not frames:
        note = (
            "<p>trials.json records no clouds (written before the rollout recorded them): "
            "<code>dvc repro rollout</code> records them.</p>"
        )
    else:
        note = (
            "<p>Below the path and the force: the cloud each policy was fed at fixed steps of the trial, seen from "
            "the side (cm): the tool's points coloured by the SCField's contact probability c and sized by its "
            "force magnitude where the policy sees a field, in the policy's colour where it does not; the "
            "surface's points light grey, the pads' markers dark grey; each step's time dotted on the force.</p>"
        )
    return (
        f"A {TASK_NAMES[task]} rollout: {pair[0]} beside {pair[1]}",
        note + report_figure(fig, div_id=f"rollout-{task}"),
    )


def policy_sections(
    metrics: Mapping[str, Any], trials: Mapping[str, Any], demos: Mapping[str, Any]
) -> list[tuple[str, str]]:
    """The policy chapter's sections: per task its table (or "not run") and its rollout figure."""
    out: list[tuple[str, str]] = []
    for task in TASKS:
        spec = TABLES[task]
        if task not in metrics:
            out.append(
                (
                    spec.heading,
                    f"<p>not run: the config's <code>policy.tasks</code> does not list {task}, so the rollout "
                    f"has no {TASK_NAMES[task]} trials.</p>",
                )
            )
            continue
        n = {s: next(iter(metrics[task].values()))[s]["trials"] for s in SPLITS}
        intro = (
            f"The rollout's paired trials ({n['seen']} on seen tools, {n['unseen']} on unseen ones, at table "
            f"heights the demos lack), in the shape of the paper's {spec.paper}. Rates: successes / trials "
            "(Wilson 95 %); means: bootstrap 95 %. " + demos_line(task, demos)
        )
        body = markdown_to_html("\n".join([intro, "", *task_table(task, metrics[task])]))
        out.append((spec.heading, body))
        if (fig := rollout_section(task, trials.get(task, {}))) is not None:
            out.append(fig)
    return out
