"""The README's results table, written from evaluate's metrics (artifacts/eval/metrics.json), never by hand."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

# (split key, column prefix, the reference: sim frames against their labels, real splits against the oracle)
SPLITS = (("sim", "sim", ""), ("real_scraper", "scraper", "_oracle"), ("real_crayon", "crayon", "_oracle"))
METRICS = (("f1", "F1"), ("f1_cal", "f1_cal"), ("force_nmse", "nMSE"))
BEGIN, END = "<!-- begin: scf report --table -->", "<!-- end: scf report --table -->"


def _cell(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def metrics_table(metrics: Mapping[str, float | None], variants: Sequence[str]) -> str:
    """One markdown row per variant: F1, f1_cal and force nMSE on sim, real scrapers and real crayons."""
    head = [f"{prefix} {label}" for _, prefix, _ in SPLITS for _, label in METRICS]
    lines = ["| variant | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    for v in variants:
        cells = [_cell(metrics.get(f"{split}.{v}.{m}{ref}")) for split, _, ref in SPLITS for m, _ in METRICS]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def replace_block(text: str, block: str) -> str:
    """`text` with what stands between the BEGIN and END markers replaced by `block`; ValueError without them."""
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"expected the markers {BEGIN} and {END}, found {'neither' if start < 0 else 'no end'}")
    return text[: start + len(BEGIN)] + "\n" + block + "\n" + text[end:]
