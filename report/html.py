"""Offline HTML: figure fragments, standalone pages and the report page, plus a tiny markdown converter.

Every page embeds plotly.js inline once and references no external URL, so it works offline; div ids
derive from the figure's content, so the same figures give the same bytes. A standalone page (the evaluate
and diagnose stages' views) carries plotly.js as it is; the report page carries it gzip'd and base64'd (the
page stays under 3 MB) and draws its figures from JSON specs once a small loader has unpacked it.
"""

from __future__ import annotations

import base64
import functools
import gzip
import hashlib
import html
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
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
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f'<meta name="viewport" content="width=device-width, initial-scale=1">\n<title>{t}</title>\n'
        f"<style>{_CSS}</style>\n"
        f'<script type="text/javascript">{plotly_js()}</script>\n'
        f"</head>\n<body>\n<h1>{t}</h1>\n{body}\n</body>\n</html>\n"
    )


def standalone_html(fig: go.Figure, title: str) -> str:
    """A full page of one figure with plotly.js embedded inline: opens offline, no CDN."""
    return _page(title, figure_div(fig))


#: the report page's own style: a compact first screen (the answer) in a grid, a one-line table of contents
_REPORT_CSS = """
h1 { font-size: 1.45em; margin: .2em 0 .1em; }
nav#toc { position: sticky; top: 0; background: #fff; z-index: 10; padding: .25em 0; border-bottom: 1px solid #eee;
          font-size: .92em; }
nav#toc a { margin-right: 1.1em; text-decoration: none; color: #1a5fb4; white-space: nowrap; }
#answer { display: grid; grid-template-columns: auto 1fr; gap: .2em 1.6em; align-items: start; }
#answer h2 { font-size: 1.05em; border: none; margin: .5em 0 .2em; padding: 0; }
#answer .results { width: min-content; }  /* the notes wrap to the table's width, the verdicts take the rest */
#answer .frame { grid-column: 1 / span 2; }
#answer p, #answer ul { margin: .25em 0; font-size: .9em; }
table.headline { font-size: .82em; margin: .2em 0; white-space: nowrap; }
table.headline th, table.headline td { padding: .12em .4em; }
table.headline td.paper, table.headline th.paper { color: #777; font-style: italic; }
table.headline td.best { font-weight: bold; }
/* the paper's claims scroll in their box, so the frame stays on the first screen */
ul.orderings { list-style: none; padding: 0; max-height: 18em; overflow-y: auto; }
ul.orderings li { margin: .05em 0; }
.holds { color: #1b7f3b; font-weight: bold; } .fails { color: #b42318; font-weight: bold; }
.next code { font-size: 1.05em; background: #eef3fb; }
section.chapter, section#answer, .part, details { scroll-margin-top: 2.6em; }  /* below the sticky contents */
p.question { color: #555; font-style: italic; margin-top: -.4em; }
details { margin: .4em 0; } details > summary { cursor: pointer; color: #1a5fb4; }
details > summary h3 { display: inline; font-size: 1em; }
.plotly-figure .no-plotly { color: #777; font-style: italic; }
svg { max-width: 100%; height: auto; }
"""

#: the page's loader: unpacks the gzip'd plotly.js (DecompressionStream: Chrome 80, Firefox 113, Safari 16.4),
#: runs it (and drops the element: the DOM keeps no 4.8 MB text), then draws every figure spec in document order;
#: a spec inside a closed <details> waits until it opens
#: (3-D scenes cost a WebGL context and a second each). data-plotly on <html> says how it went (tests read it).
_LOADER = """(function(){
var root=document.documentElement;
function say(m){root.setAttribute('data-plotly',m);}
function draw(s){if(s.getAttribute('data-drawn'))return;s.setAttribute('data-drawn','1');
var f=JSON.parse(s.textContent),gd=document.getElementById(s.getAttribute('data-target'));
Plotly.newPlot(gd,f.data,f.layout,f.config).then(function(){if(f.frames)return Plotly.addFrames(gd,f.frames);});}
function drawAll(){var specs=document.querySelectorAll('script.plotly-spec');
for(var i=0;i<specs.length;i++){(function(s){var d=s.closest('details');
if(d&&!d.open){d.addEventListener('toggle',function(){if(d.open)draw(s);});}else{draw(s);}})(specs[i]);}
say('ready');root.setAttribute('data-plotly-ms',String(Math.round(performance.now())));}
try{var b=atob(document.getElementById('plotly-gz').textContent),u=new Uint8Array(b.length);
for(var i=0;i<b.length;i++)u[i]=b.charCodeAt(i);
new Response(new Blob([u]).stream().pipeThrough(new DecompressionStream('gzip'))).text().then(function(js){
var el=document.createElement('script');el.textContent=js;document.head.appendChild(el);el.remove();drawAll();},
function(e){say('failed');throw e;});}
catch(e){say('unsupported');var n=document.querySelectorAll('.plotly-figure');
for(var k=0;k<n.length;k++)n[k].insertAdjacentHTML('afterbegin','<p class="no-plotly">This browser cannot unpack the '
+'interactive figure (it needs DecompressionStream); the tables and static views stand on their own.</p>');}
})();"""


@functools.cache
def plotly_js_gzip_b64() -> str:
    """plotly.js gzip'd (mtime 0: the same bytes every time) in base64: 1.96 MB in the page instead of 4.8 MB."""
    return base64.b64encode(gzip.compress(plotly_js().encode(), compresslevel=9, mtime=0)).decode("ascii")


#: significant digits a figure's plain float lists keep in the report (a 1400-px screen resolves about 3)
DIGITS = 6


def _lighten(node: Any) -> Any:
    """A figure spec as the report ships it: float64 typed arrays as float32 (7 digits), plain float lists at DIGITS
    significant digits; the same picture at about half the bytes."""
    if isinstance(node, dict):
        if node.get("dtype") == "f8" and isinstance(node.get("bdata"), str):
            a = np.frombuffer(base64.b64decode(node["bdata"]), dtype="<f8").astype("<f4")
            return {**node, "dtype": "f4", "bdata": base64.b64encode(a.tobytes()).decode("ascii")}
        return {k: _lighten(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_lighten(v) for v in node]
    if isinstance(node, float) and math.isfinite(node):
        return float(f"{node:.{DIGITS}g}")
    return node


def _used_template(spec: dict) -> None:
    """Keep the template's defaults only for the trace types the figure draws (a template holds every type's)."""
    used = {t.get("type", "scatter") for t in spec.get("data", [])}
    for fr in spec.get("frames", []):
        used |= {t.get("type", "scatter") for t in fr.get("data", [])}
    data = spec.get("layout", {}).get("template", {}).get("data")
    if isinstance(data, dict):
        spec["layout"]["template"]["data"] = {k: v for k, v in data.items() if k in used}


def report_figure(fig: go.Figure, div_id: str | None = None) -> str:
    """A figure the report page's loader draws: an empty graph div and the figure (data, layout, frames, config)
    as JSON in a non-executed <script>; nothing runs before plotly.js is unpacked. Put it inside a closed
    <details> to draw it only when the reader opens it."""
    div_id = div_id or _div_id(fig)
    spec = json.loads(fig.to_json())
    _used_template(spec)
    spec = _lighten(spec)
    spec["config"] = PLOTLY_CONFIG
    height = int(fig.layout.height) if fig.layout.height else 500
    text = json.dumps(spec, separators=(",", ":"), sort_keys=True).replace("</", "<\\/")  # no </script> inside
    return (
        f'<div class="plotly-figure"><div id="{div_id}" class="plotly-graph-div" style="height:{height}px;'
        f' width:100%;"></div><script type="application/json" class="plotly-spec" data-target="{div_id}">{text}'
        "</script></div>"
    )


@dataclass(frozen=True)
class Chapter:
    """One part of the report, answering one question: an id (its anchor in the table of contents), a title, the
    question in a line, and its sections (heading, HTML fragment); folded: each section in a closed <details>."""

    cid: str
    title: str
    question: str
    sections: tuple[tuple[str, str], ...]
    folded: bool = False


def render_report(title: str, first_screen: str, chapters: Sequence[Chapter]) -> str:
    """One self-contained page: the title, a one-line table of contents of the chapters, the first screen (the
    answer, static HTML: it shows before any script runs), then each chapter as a <section> with its sections;
    plotly.js once, gzip'd, unpacked by the loader at the end of <body>, which then draws the report_figure specs."""
    t = html.escape(title)
    toc = "".join(f'<a href="#{c.cid}">{k}. {html.escape(c.title)}</a>' for k, c in enumerate(chapters, start=1))
    body = [
        f'<nav id="toc"><a href="#answer">The answer</a>{toc}</nav>',
        f'<section id="answer">{first_screen}</section>',
    ]
    for c in chapters:
        parts = []
        for k, (heading, fragment) in enumerate(c.sections):
            sid = f"{c.cid}-{k}"
            parts.append(
                f'<details id="{sid}"><summary><h3>{html.escape(heading)}</h3></summary>\n{fragment}\n</details>'
                if c.folded
                else f'<div class="part" id="{sid}"><h3>{html.escape(heading)}</h3>\n{fragment}</div>'
            )
        body.append(
            f'<section id="{c.cid}" class="chapter">\n<h2>{html.escape(c.title)}</h2>\n'
            f'<p class="question">{html.escape(c.question)}</p>\n' + "\n".join(parts) + "\n</section>"
        )
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f'<meta name="viewport" content="width=device-width, initial-scale=1">\n<title>{t}</title>\n'
        f"<style>{_CSS}{_REPORT_CSS}</style>\n</head>\n<body>\n<h1>{t}</h1>\n"
        + "\n".join(body)
        + f'\n<script type="application/octet-stream" id="plotly-gz">{plotly_js_gzip_b64()}</script>\n'
        f"<script>{_LOADER}</script>\n</body>\n</html>\n"
    )


def folded_markdown(md: str) -> list[tuple[str, str]]:
    """Sections (heading, HTML) of a markdown document cut at its `###` headings (the evaluate stage's tables.md:
    one per table), the text before the first as a section of its own ("About these tables")."""
    blocks: list[tuple[str, list[str]]] = [("About these tables", [])]
    for line in md.splitlines():
        m = re.match(r"^###\s+(.*?)\s*#*\s*$", line.strip())
        if m:
            blocks.append((m.group(1), []))
        else:
            blocks[-1][1].append(line)
    return [(h, markdown_to_html("\n".join(lines))) for h, lines in blocks if any(s.strip() for s in lines)]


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

    head = "".join(cell("th", h, a) for h, a in zip(header, aligns, strict=False))
    body = "\n".join(
        "<tr>" + "".join(cell("td", c, a) for c, a in zip(r, aligns, strict=False)) + "</tr>" for r in rows
    )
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
