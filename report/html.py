"""Offline HTML: figure fragments, standalone pages and the report page, plus a tiny markdown converter.

Every page embeds plotly.js inline once and references no external URL, so it works offline; div ids
derive from the figure's content, so the same figures give the same bytes.
"""

from __future__ import annotations

import hashlib
import html
import re
from collections.abc import Iterable, Sequence

import plotly.graph_objects as go

#: plotly config for every figure: no "Produced with Plotly" link (an external href) in the modebar
PLOTLY_CONFIG = {"displaylogo": False, "responsive": True}


_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 0 auto; max-width: 1280px;
       padding: 1em 2em; color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #ddd; padding-bottom: .3em; }
h2 { border-bottom: 1px solid #eee; padding-bottom: .2em; margin-top: 1.6em; }
section { margin-bottom: 2em; }
table { border-collapse: collapse; margin: .8em 0 1.2em; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .3em .7em; }
th { background: #f4f5f7; }
tbody tr:nth-child(even) { background: #fafafa; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
code { background: #f4f5f7; padding: 0 .25em; border-radius: 3px; }
.plotly-figure { margin: .5em 0 1.5em; }
"""


def _div_id(fig: go.Figure) -> str:
    return "fig-" + hashlib.sha1(fig.to_json().encode()).hexdigest()[:12]


def figure_div(fig: go.Figure, div_id: str | None = None) -> str:
    """An HTML fragment of the figure without plotly.js (the page embeds it once). The div id derives
    from the figure's content unless given (deterministic bytes; pass one for duplicate figures)."""
    height = fig.layout.height
    body = fig.to_html(
        full_html=False,
        include_plotlyjs=False,
        include_mathjax=False,
        config=PLOTLY_CONFIG,
        div_id=div_id or _div_id(fig),
        default_height=f"{int(height)}px" if height else "500px",
        auto_play=False,  # a figure with frames (a slider) waits for the reader; no effect on the others
    )
    return f'<div class="plotly-figure">{body}</div>'


def plotly_js() -> str:
    """The plotly.js bundle shipped with the installed plotly package (no network)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def _page(title: str, body: str) -> str:
    t = html.escape(title)
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{t}</title>\n"
        f"<style>{_CSS}</style>\n"
        f"<script type=\"text/javascript\">{plotly_js()}</script>\n"
        f"</head>\n<body>\n<h1>{t}</h1>\n{body}\n</body>\n</html>\n"
    )


def standalone_html(fig: go.Figure, title: str) -> str:
    """A full page of one figure with plotly.js embedded inline: opens offline, no CDN."""
    return _page(title, figure_div(fig))


def render_report(
    title: str, sections: Iterable[tuple[str, str]], tables_markdown: str | None = None
) -> str:
    """One self-contained page: plotly.js inline once in <head>, the markdown tables (GitHub pipe tables,
    with headings and paragraphs around them) as a first "Tables" section of real <table>s, then each
    (heading, html_fragment) as a <section> with an <h2>. Fragments are inserted as they are (HTML)."""
    parts = []
    if tables_markdown:
        parts.append(_section("Tables", markdown_to_html(tables_markdown), "tables"))
    for k, (heading, fragment) in enumerate(sections):
        parts.append(_section(heading, fragment, f"section-{k}"))
    return _page(title, "\n".join(parts))


def _section(heading: str, fragment: str, sid: str) -> str:
    return f'<section id="{sid}">\n<h2>{html.escape(heading)}</h2>\n{fragment}\n</section>'


_SEP_CELL = re.compile(r"^\s*:?-{1,}:?\s*$")
#: a number (or n/a) with optional suffixes: %, [interval], (note), ±error — right-aligned cells
_NUMBER = re.compile(r"^([+\-−]?(\d+(\.\d*)?|\.\d+)([eE][+\-]?\d+)?|n/a)(\s*(%|\[[^\]]*\]|\([^)]*\)|±.*))*$")


def split_row(line: str) -> list[str]:
    """Cells of one pipe-table row: optional outer pipes, `\\|` is a literal pipe, cells stripped."""
    s = line.strip()
    if s.startswith("|"):
        s = s[1:]
    if s.endswith("|") and not s.endswith("\\|"):
        s = s[:-1]
    cells, cur, i = [], [], 0
    while i < len(s):
        ch = s[i]
        if ch == "\\" and i + 1 < len(s) and s[i + 1] == "|":
            cur.append("|")
            i += 2
            continue
        if ch == "|":
            cells.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
        i += 1
    cells.append("".join(cur).strip())
    return cells


def _is_separator(line: str) -> bool:
    if "-" not in line:
        return False
    cells = split_row(line)
    return bool(cells) and all(_SEP_CELL.match(c) for c in cells)


def _align(cell: str) -> str | None:
    c = cell.strip()
    if c.startswith(":") and c.endswith(":"):
        return "center"
    if c.endswith(":"):
        return "right"
    if c.startswith(":"):
        return "left"
    return None


def parse_pipe_table(lines: Sequence[str]) -> tuple[list[str], list[str | None], list[list[str]]]:
    """(header, alignments, rows) of a pipe table given as its lines (header, separator, body).
    Body rows are padded with empty cells or cut to the header's width, as GitHub renders them."""
    if len(lines) < 2 or not _is_separator(lines[1]):
        raise ValueError("a pipe table needs a header row and a separator row")
    header = split_row(lines[0])
    aligns = [_align(c) for c in split_row(lines[1])]
    n = len(header)
    aligns = (aligns + [None] * n)[:n]
    rows = [(split_row(ln) + [""] * n)[:n] for ln in lines[2:]]
    return header, aligns, rows


def _inline(text: str) -> str:
    out = html.escape(text, quote=False)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    out = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)
    return out


def table_html(header: Sequence[str], aligns: Sequence[str | None], rows: Sequence[Sequence[str]]) -> str:
    def cell(tag: str, text: str, align: str | None) -> str:
        attrs = f' style="text-align:{align}"' if align else ""
        if tag == "td" and align is None and _NUMBER.match(text.strip()):
            attrs = ' class="num"'
        return f"<{tag}{attrs}>{_inline(text)}</{tag}>"

    head = "".join(cell("th", h, a) for h, a in zip(header, aligns))
    body = "\n".join("<tr>" + "".join(cell("td", c, a) for c, a in zip(r, aligns)) + "</tr>" for r in rows)
    return f"<table>\n<thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody>\n</table>"


def markdown_to_html(md: str) -> str:
    """GitHub pipe tables → <table>; `#`..`######` headings → <h3>..<h6> (the page owns h1/h2);
    other non-blank runs → <p>; everything escaped. Enough for the evaluate stage's tables.md."""
    lines = md.splitlines()
    out: list[str] = []
    para: list[str] = []

    def flush() -> None:
        if para:
            out.append("<p>" + _inline(" ".join(s.strip() for s in para)) + "</p>")
            para.clear()

    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        if not stripped:
            flush()
            i += 1
            continue
        m = re.match(r"^(#{1,6})\s+(.*?)\s*#*\s*$", stripped)
        if m:
            flush()
            level = min(6, len(m.group(1)) + 2)
            out.append(f"<h{level}>{_inline(m.group(2))}</h{level}>")
            i += 1
            continue
        if "|" in stripped and i + 1 < len(lines) and _is_separator(lines[i + 1]):
            flush()
            j = i + 2
            while j < len(lines) and lines[j].strip() and "|" in lines[j]:
                j += 1
            out.append(table_html(*parse_pipe_table(lines[i:j])))
            i = j
            continue
        para.append(line)
        i += 1
    flush()
    return "\n".join(out)
