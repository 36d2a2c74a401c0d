"""The report's first screen, the answer in a minute: each variant's F1 and force nMSE on the three scored splits
beside the paper's Tables I–II, which of the paper's orderings hold, the diagnosis in one sentence, and the command to
run next. Plain HTML from the evaluate and diagnose stages' JSON (metrics.json keys `{split}.{variant}.{metric}`,
`orderings.{key}.*`; diagnose.json), so it shows before any script runs.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

from learning.orderings import ORDERINGS, PAPER_TABLES, Ordering
from report.tables import NA

#: the splits of the headline, as the paper's tables name them
HEADLINE_SPLITS = {
    "sim": "sim (Table I)",
    "real_scraper": "real scrapers (Table II)",
    "real_crayon": "real crayons (Table II)",
}


def _num(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and math.isfinite(x) else None


def truth_suffix(metrics: Mapping[str, Any], split: str, variant: str = "aligned") -> str:
    """ "_oracle" where the real split was scored against the world's oracle (the truth), else "" (the pseudo-GT;
    on sim the labels are the truth)."""
    return "_oracle" if split != "sim" and f"{split}.{variant}.f1_oracle" in metrics else ""


def _cell(x: float | None, digits: int = 2, cls: str = "") -> str:
    attr = f' class="num {cls}"' if cls else ' class="num"'
    return f"<td{attr}>{NA if x is None else f'{x:.{digits}f}'}</td>"


def headline_table(metrics: Mapping[str, Any], variants: Sequence[str]) -> str:
    """Per variant and split: our F1 and force nMSE (against the truth), the paper's F1 and force MSE (N², its rig:
    compare the order, not the scale) in grey beside them; the best of ours per column in bold; n/a where nothing
    is scored, — where the paper reports no such row."""
    splits = [
        s for s in HEADLINE_SPLITS if any(f"{s}.{v}.f1{truth_suffix(metrics, s, v)}" in metrics for v in variants)
    ]
    head1 = "".join(
        f'<th colspan="4">{html.escape(HEADLINE_SPLITS[s])}{" vs oracle" if truth_suffix(metrics, s) else ""}</th>'
        for s in splits
    )
    head2 = "".join(
        '<th>F1</th><th class="paper">paper</th><th>nMSE</th><th class="paper">paper MSE</th>' for _ in splits
    )
    ours = {
        (s, v, m): _num(metrics.get(f"{s}.{v}.{m}{truth_suffix(metrics, s, v)}"))
        for s in splits
        for v in variants
        for m in ("f1", "force_nmse")
    }
    best = {}
    for s in splits:
        for m, pick in (("f1", max), ("force_nmse", min)):
            vals = [x for v in variants if (x := ours[s, v, m]) is not None]
            best[s, m] = pick(vals) if vals else None
    rows = []
    for v in variants:
        cells = [f"<td>{html.escape(v)}</td>"]
        for s in splits:
            cell = PAPER_TABLES.get(s, {}).get(v)
            for m, digits in (("f1", 2), ("force_nmse", 2)):
                x = ours[s, v, m]
                cells.append(_cell(x, digits, "best" if x is not None and x == best[s, m] else ""))
                paper = None if cell is None else cell.f1 if m == "f1" else cell.force_mse
                text = (
                    "—" if cell is None else NA if paper is None else (f"{paper:.3f}" if m == "f1" else f"{paper:.4f}")
                )
                cells.append(f'<td class="num paper">{text}</td>')
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return (
        f'<table class="headline" id="headline-table"><thead><tr><th rowspan="2">variant</th>{head1}</tr>'
        f"<tr>{head2}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
    )


def _group(o: Ordering) -> str:
    """Orderings of one claim against several variants (NCF worst, against each) read as one line."""
    return o.claim.split(" (against ")[0]


def orderings_summary(metrics: Mapping[str, Any], orderings: Sequence[Ordering] = ORDERINGS) -> tuple[str, int, int]:
    """(HTML list, holds, judged): each of the paper's orderings with its verdict and effect [interval]; a claim
    judged against several variants is one line with the count that holds."""
    groups: dict[str, list[tuple[Ordering, float | None]]] = {}
    for o in orderings:
        if f"orderings.{o.key}.holds" in metrics:
            groups.setdefault(_group(o), []).append((o, _num(metrics[f"orderings.{o.key}.holds"])))
    items, holds, judged = [], 0, 0
    for claim, members in groups.items():
        known = [(o, h) for o, h in members if h is not None]
        n_hold = sum(1 for _, h in known if h == 1.0)
        holds, judged = holds + n_hold, judged + len(known)
        if not known:
            items.append(f'<li><span class="na">n/a</span> {html.escape(claim)}</li>')
            continue
        if len(members) == 1:
            o = members[0][0]
            e, lo, hi = (_num(metrics.get(f"orderings.{o.key}.{k}")) for k in ("effect", "effect_lo", "effect_hi"))
            detail = f" ({e:+.2f} [{lo:+.2f}, {hi:+.2f}])" if None not in (e, lo, hi) else ""
        else:
            # the side that differs across the group: the others of "X the lowest" (worse), of "X the worst" (better)
            one = len({o.better for o, _ in members}) == 1
            detail = (
                f" (against {n_hold} of {len(known)}: "
                + ", ".join(f"{o.worse if one else o.better} {'✓' if h == 1.0 else '✗'}" for o, h in known)
                + ")"
            )
        ok = n_hold == len(known)
        items.append(
            f'<li><span class="{"holds" if ok else "fails"}">{"holds" if ok else "fails"}</span> '
            f"{html.escape(claim)}{html.escape(detail)}</li>"
        )
    return f'<ul class="orderings" id="orderings-summary">{"".join(items)}</ul>', holds, judged


def _um(x: float) -> str:
    return f"{x * 1e6:.1f} µm"


def diagnose_sentence(d: Mapping[str, Any], loop_rows: Sequence[Mapping[str, Any]] = ()) -> str:
    """The diagnosis in one sentence: what the sensor model misses and the held-out marker error per step of the
    greedy search (and per recorded step of the loop, where it has any), against the noise floor."""
    h = d["heldout_rmse"]
    floor = h["noise_floor"]
    steps = " → ".join(f"{html.escape(s.get('added') or 'model')} {_um(s['heldout_rmse'])}" for s in d.get("steps", []))
    accepted = list(d.get("accepted", []))
    if accepted:
        what = (
            f"the sensor model misses <b>{html.escape(', '.join(accepted))}</b>: adding "
            f"{'it' if len(accepted) == 1 else 'them'} brings the held-out marker error from {_um(h['model'])} to "
            f"{_um(h['final'])}"
        )
    elif d.get("ambiguous"):
        pairs = "; ".join(" or ".join(p) for p in d["ambiguous"])
        what = f"diagnose cannot tell {html.escape(pairs)} apart: the held-out marker error stays {_um(h['model'])}"
    else:
        what = f"no library effect lowers the held-out marker error ({_um(h['model'])})"
    u = d.get("unexplained", {})
    rest = (
        "; structure no effect explains remains (carried by "
        f"{html.escape(', '.join(u.get('covariates') or []) or 'no single covariate')})"
        if u.get("flag")
        else ""
    )
    sentence = (
        f"<b>Diagnosis:</b> {what} against a noise floor of {_um(floor)} ({h['final'] / floor:.1f}× it at the "
        f"end; per step: {steps}){rest}."
    )
    if loop_rows:
        per = " → ".join(f"{html.escape(str(r['step']))} {_um(r['rmse']['model'])}" for r in loop_rows)
        f1 = [r["real_scraper"]["sim-only"]["f1"] for r in loop_rows if "real_scraper" in r]
        sentence += (
            f" <b>The loop</b> (loop.json): {per}"
            + (
                f"; sim-only's real-scraper F1 {' → '.join(f'{x:.2f}' for x in f1)}"
                if len(f1) == len(loop_rows)
                else ""
            )
            + "."
        )
    return f'<p id="diagnose-verdict">{sentence}</p>'


def next_commands(d: Mapping[str, Any]) -> list[str]:
    """What to run next, from the diagnosis: switch on the accepted effects the model lacks, apply the remedies
    not yet applied, then rerun and keep the step; when nothing is left, compare the steps."""
    have = {e["name"] for e in d.get("model", [])}
    cmds = [f"scf effects add {n}" for n in d.get("accepted", []) if n not in have]
    if any(
        d.get(k, {}).get("remedy") and not d.get(k, {}).get("applied") for k in ("rest", "in_hand_drift", "geometry")
    ):
        cmds.append("scf effects remedies --apply")
    if cmds:
        return [*cmds, "scf run", "scf loop record NAME"]
    return ["scf loop show"]


def next_html(d: Mapping[str, Any]) -> str:
    cmds = next_commands(d)
    why = (
        "switch the diagnosed effects and remedies on, rerun what they invalidate, keep the step:"
        if cmds[0] != "scf loop show"
        else "nothing left to switch on: compare the loop's steps with"
    )
    return (
        f'<p class="next" id="next-step"><b>Next:</b> {why} '
        + " then ".join(f"<code>{html.escape(c)}</code>" for c in cmds)
        + "</p>"
    )


def first_screen(
    metrics: Mapping[str, Any],
    variants: Sequence[str],
    diagnosis: Mapping[str, Any],
    frame_html: str,
    loop_rows: Sequence[Mapping[str, Any]] = (),
) -> str:
    """The answer: the headline table, the orderings beside it, the diagnosis and the next command, then the real
    scraper frame (frame_html, e.g. report.frame_svg's) across the width."""
    orderings, holds, judged = orderings_summary(metrics)
    truth = "the world's oracle" if any(k.endswith("_oracle") for k in metrics) else "the pseudo-GT"
    return (
        f'<div class="results"><h2>Does it work, and how does it compare with the paper?</h2>'
        f"{headline_table(metrics, variants)}"
        f"<p>F1 at c ≥ 0.5 and force nMSE (MSE over the mean squared true force; 1 = predicting no force) against "
        f"{truth} on the real splits; in grey the paper's F1 and force MSE in N² (its rig: compare orders, not "
        f'scales). Intervals and paired tests: <a href="#tables">the full tables</a>.</p></div>'
        f'<div class="verdicts"><h2>The paper\'s orderings: {holds} of {judged} hold</h2>{orderings}'
        f"{diagnose_sentence(diagnosis, loop_rows)}{next_html(diagnosis)}</div>"
        f'<div class="frame" id="first-frame">{frame_html}</div>'
    )
