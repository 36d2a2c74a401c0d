"""The report page in a real browser, as a reader sees it: Debian's headless Chromium loads a page built by
render_report from file://, offline, in a 1400 x 900 window. The first screen must hold the whole headline table
(with the paper's values) and the whole side-by-side frame: a probe script measures their boxes once the page is
parsed and writes them into the DOM Chromium dumps (tests/stages/test_train_stage.py runs the same check on the
report of the pipeline's stage). Every table-of-contents entry must lead to a section, plotly.js must unpack and
draw every figure (the probe opens the folded ones) with no console error; a screenshot is saved.

Console errors: Chromium (--enable-logging=stderr) logs every console message as an `INFO:CONSOLE`
line whatever its level, so levels cannot be told apart from stderr alone. The test therefore injects a
small probe at the top of <head> that re-logs console.error calls, uncaught errors, unhandled promise
rejections and failed resource loads with the prefix SCF-CONSOLE-ERROR and records them on <html> as
data-console-errors (read back from --dump-dom). stderr CONSOLE lines with "Uncaught", an ERROR level or
the prefix all count. A control page with a deliberate error checks that the detection detects.

Chromium missing: skipped with the install command, except in CI (env CI set), where it fails — setup
installs it there.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from report import figures as F
from report import frame_svg as S
from report import headline
from report import html as H

SKIP_MESSAGE = "Chromium is not installed: run `apt-get install -y chromium` (make setup does this as root)"
PREFIX = "SCF-CONSOLE-ERROR"
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--enable-logging=stderr",
    "--v=0",
    # software WebGL for the 3-D views without a GPU; without it Chromium >= 137 logs a deprecation
    # and may refuse WebGL, and plotly's scenes would not render
    "--enable-unsafe-swiftshader",
)
PROBE = (
    "<script>(function(){var errs=[];"
    "function rec(m){m=String(m);errs.push(m);"
    "document.documentElement.setAttribute('data-console-errors',JSON.stringify(errs));"
    "console.log('" + PREFIX + ": '+m);}"
    "var orig=console.error;console.error=function(){"
    "rec(Array.prototype.map.call(arguments,String).join(' '));return orig.apply(console,arguments);};"
    "window.addEventListener('error',function(e){if(e.target&&e.target!==window){"
    "rec('resource failed: '+(e.target.src||e.target.href||e.target.tagName));}"
    "else{rec('error event: '+e.message);}},true);"
    "window.addEventListener('unhandledrejection',function(e){rec('Unhandled rejection: '+e.reason);});"
    "})();</script>"
)
CONSOLE_LINE = re.compile(r":(?P<level>[A-Z]+):CONSOLE[^\]]*\]\s*(?P<msg>.*)")


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail(SKIP_MESSAGE)
        pytest.skip(SKIP_MESSAGE)
    return exe


def _run(exe: str, tmp: Path, name: str, *args: str) -> subprocess.CompletedProcess[str]:
    profile = tmp / f"profile-{name}"
    cmd = [exe, *FLAGS, f"--user-data-dir={profile}", "--virtual-time-budget=5000", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=tmp)
    (tmp / f"{name}.stderr.txt").write_text(proc.stderr)
    assert proc.returncode == 0, f"chromium exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    return proc


def console_errors(stderr: str, dom: str | None = None) -> list[str]:
    """Console errors from Chromium's stderr log (and the probe's record in a dumped DOM)."""
    errors = []
    for line in stderr.splitlines():
        m = CONSOLE_LINE.search(line)
        if m and (m["level"] in ("ERROR", "FATAL") or "Uncaught" in m["msg"] or PREFIX in m["msg"]):
            errors.append(m["msg"])
    if dom is not None:
        m = re.search(r'data-console-errors="([^"]*)"', dom)
        if m:
            errors.extend(f"(DOM) {e}" for e in json.loads(html.unescape(m[1])))
    return errors


def _with_probe(page: str) -> str:
    head = page.index("<head>") + len("<head>")
    return page[:head] + PROBE + page[head:]


#: the first screen a researcher sees (the acceptance's size)
SCREEN = (1400, 900)
#: records, once the page is parsed (the first screen is static HTML: no script draws it), the viewport, the boxes
#: of the headline table, its paper cells and the side-by-side frame, and each table-of-contents target. The boxes
#: are the 1400 x 900 screen's: the page's flow depends on the width alone (no vh units), and --dump-dom gives the
#: page a 1400-wide viewport whose height is the window's less Chromium's frame (757 px here)
LAYOUT_PROBE = (
    "<script>document.addEventListener('DOMContentLoaded',function(){"
    "function box(e){if(!e)return null;var b=e.getBoundingClientRect();"
    "return {top:b.top,left:b.left,bottom:b.bottom,right:b.right,width:b.width,height:b.height};}"
    "var paper=document.querySelectorAll('#headline-table td.paper');"
    "var out={w:window.innerWidth,h:window.innerHeight,"
    "headline:box(document.getElementById('headline-table')),frame:box(document.getElementById('first-frame-svg')),"
    "paper:[].map.call(paper,function(td){return {text:td.textContent,bottom:box(td).bottom,right:box(td).right};}),"
    "toc:[].map.call(document.querySelectorAll('nav#toc a'),function(a){var id=a.getAttribute('href').slice(1),"
    "t=document.getElementById(id);return {id:id,height:t?box(t).height:-1};})};"
    "document.documentElement.setAttribute('data-layout',JSON.stringify(out));});</script>"
)
#: opens every <details> once the page is parsed, so the loader draws every figure (the folded 3-D ones too)
UNFOLD_PROBE = (
    "<script>document.addEventListener('DOMContentLoaded',function(){"
    "[].forEach.call(document.querySelectorAll('details'),function(d){d.open=true;});});</script>"
)


def render_first_screen(
    exe: str, tmp: Path, page: str, name: str = "page", shot: bool = True, unfold: bool = True
) -> tuple[dict, str]:
    """(layout, dumped DOM) of the page in a 1400-wide window with the probes (every <details> opened: unfold), no
    console error; and a screenshot of the first screen as a reader opens it (nothing unfolded), where asked."""
    head = page.index("<head>") + len("<head>")
    size = f"--window-size={SCREEN[0]},{SCREEN[1]}"
    probed = tmp / f"{name}.html"
    probed.write_text(
        page[:head] + PROBE + LAYOUT_PROBE + (UNFOLD_PROBE if unfold else "") + page[head:], encoding="utf-8"
    )
    proc = _run(exe, tmp, f"{name}-dom", size, "--dump-dom", probed.resolve().as_uri())
    dom = proc.stdout
    (tmp / f"{name}-dom.html").write_text(dom)
    assert console_errors(proc.stderr, dom) == []
    m = re.search(r'data-layout="([^"]*)"', dom)
    assert m, "the layout probe did not run"
    if shot:
        plain = tmp / f"{name}-plain.html"
        plain.write_text(_with_probe(page), encoding="utf-8")
        png = tmp / f"{name}-first-screen.png"
        proc = _run(exe, tmp, f"{name}-shot", size, f"--screenshot={png}", plain.resolve().as_uri())
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000  # blank: ~5 kB
        assert console_errors(proc.stderr) == []
    return json.loads(html.unescape(m[1])), dom


def assert_first_screen(
    layout: dict, dom: str, paper_values: tuple[str, ...] = ("0.534", "0.587", "0.657"), drawn: bool = True
) -> None:
    """The acceptance, as the reader sees it: in the first 1400 x 900 screen, the whole headline table with the
    paper's values and the whole side-by-side frame; every table-of-contents entry leads to a section that is
    there; plotly unpacked and (drawn) drew every figure, the folded ones opened by the probe."""
    w, h = SCREEN
    assert layout["w"] == w, layout
    for key in ("headline", "frame"):
        b = layout[key]
        assert b is not None, f"{key}: not on the page"
        assert b["width"] > 300 and b["height"] > 150, (key, b)
        assert 0 <= b["top"] and b["bottom"] <= h and 0 <= b["left"] and b["right"] <= w, (key, b, "outside the screen")
    texts = [c["text"] for c in layout["paper"]]
    for v in paper_values:
        assert v in texts, (v, texts)
    assert all(c["bottom"] <= h and c["right"] <= w for c in layout["paper"])
    assert len(layout["toc"]) >= 6, layout["toc"]
    assert all(t["height"] > 0 for t in layout["toc"]), [t for t in layout["toc"] if t["height"] <= 0]
    assert 'data-plotly="ready"' in dom, re.findall(r'data-plotly="[^"]*"', dom)
    specs = dom.count('class="plotly-spec"')
    assert specs and (not drawn or dom.count('class="plot-container plotly"') == specs), "a figure was not drawn"
    assert "WebGL is not supported" not in dom


def _report_page() -> str:
    """A page of the report's own parts (headline, static frame, chapters with a 3-D view and curves) on made-up
    numbers: every variant on every split, against the oracle on the real ones, two orderings, a diagnosis."""
    rng = np.random.default_rng(0)
    n = 200
    pts = np.c_[rng.uniform(-0.04, 0.04, n), rng.uniform(-0.002, 0.002, n), rng.uniform(0.0, 0.1, n)]
    edge = pts[:, 2] < 0.01
    c = np.clip(np.where(edge, 0.9, 0.05) + 0.05 * rng.uniform(size=n), 0.0, 1.0)
    f = np.zeros((n, 3))
    f[edge] = [0.0, 0.3, 0.5]
    curves = {
        v: [{"epoch": e, "stage": "sim", "train_loss": s / (e + 1), "val_loss": 1.2 * s / (e + 1)} for e in range(4)]
        + [{"epoch": e, "stage": "real", "train_loss": 0.2 * s, "val_loss": 0.25 * s} for e in range(2)]
        for v, s in (("aligned", 1.0), ("sim-only", 1.3))
    }
    variants = ("aligned", "sim-only", "real-only", "no-tactile", "no-prob", "bce", "tactile-2d", "ncf")
    metrics: dict[str, float | None] = {}
    for split in ("sim", "real_scraper", "real_crayon"):
        suffix = "" if split == "sim" else "_oracle"
        for k, v in enumerate(variants):
            metrics[f"{split}.{v}.f1{suffix}"] = None if v == "no-prob" else 0.7 - 0.05 * k
            metrics[f"{split}.{v}.force_nmse{suffix}"] = 0.4 + 0.05 * k
    metrics.update(
        {
            "orderings.aligned_vs_sim_only_scraper.holds": 1.0,
            "orderings.aligned_vs_sim_only_scraper.effect": 0.05,
            "orderings.aligned_vs_sim_only_scraper.effect_lo": 0.01,
            "orderings.aligned_vs_sim_only_scraper.effect_hi": 0.09,
            "orderings.focal_vs_bce_sim.holds": 0.0,
        }
    )
    diagnosis = {
        "heldout_rmse": {"model": 20e-6, "noise_floor": 8e-6, "final": 9e-6},
        "accepted": ["viscoelastic"],
        "ambiguous": [],
        "unexplained": {"flag": False, "covariates": []},
        "model": [],
        "steps": [{"added": None, "heldout_rmse": 20e-6}, {"added": "viscoelastic", "heldout_rmse": 9e-6}],
    }
    arrows = S.force_arrows(pts, [f, 0.2 * f, 1.2 * f])
    svg = S.frame_svg(
        pts,
        [
            S.Panel(name, p, a)
            for name, p, a in zip(("aligned", "sim-only", "truth"), (c, 0.2 * c, c), arrows, strict=True)
        ],
        table_z=0.0,
        svg_id="first-frame-svg",
    )
    answer = headline.first_screen(metrics, variants, diagnosis, f"<h2>a real scraper frame</h2>{svg}")
    view = H.report_figure(F.contact_view(pts, c, f, np.clip(c - 0.1, 0, 1), 1.2 * f, "scraper"), div_id="scraper")
    chapters = [
        H.Chapter(cid, cid.title(), "why?", sections)
        for cid, sections in (
            ("results", (("Scraper, frame 3", f"<details><summary>3-D</summary>{view}</details>"),)),
            ("fails", (("claims", "<p>some fail</p>"),)),
            ("diagnosis", (("d", "<p>d</p>"),)),
            ("fields", (("f", "<p>f</p>"),)),
            ("quality", (("Training curves", H.report_figure(F.curves_figure(curves))),)),
        )
    ]
    chapters.append(
        H.Chapter(
            "tables",
            "Tables",
            "all",
            tuple(
                H.folded_markdown(
                    "### T\n\n| Model | F1 Score | Force MSE |\n|:--|--:|--:|\n| aligned | 0.534 | 0.0254 |\n"
                )
            ),
            folded=True,
        )
    )
    return H.render_report("SCF report (browser test)", answer, chapters)


@pytest.mark.timeout(120)
def test_report_first_screen_in_headless_chromium(tmp_path: Path) -> None:
    exe = _chromium()
    layout, dom = render_first_screen(exe, tmp_path, _report_page())
    assert_first_screen(layout, dom)
    assert dom.count('class="plot-container plotly"') == 2  # the folded 3-D view too: the probe opened it
    assert "<td>aligned</td>" in dom and 'id="orderings-summary"' in dom and "scf effects add viscoelastic" in dom


@pytest.mark.timeout(120)
def test_first_screen_check_fails_when_the_frame_is_below_the_fold(tmp_path: Path) -> None:
    """Control: the same page with 1200 px of text above the answer fails the check, so a pass means something."""
    exe = _chromium()
    page = _report_page().replace(
        '<section id="answer">', '<div style="height:1200px">intro</div><section id="answer">'
    )
    layout, dom = render_first_screen(exe, tmp_path, page, shot=False, unfold=False)
    with pytest.raises(AssertionError, match="outside the screen"):
        assert_first_screen(layout, dom, drawn=False)


@pytest.mark.timeout(60)
def test_console_error_detection_detects(tmp_path: Path) -> None:
    """Control: a page that errors in three ways is flagged, so an empty list above means something."""
    exe = _chromium()
    page = tmp_path / "bad.html"
    body = (
        "<table><tr><td>x</td></tr></table><script>console.error('deliberate console.error');"
        "setTimeout(function(){throw new Error('deliberate throw');},0);"
        "Promise.reject('deliberate rejection');</script>"
    )
    page.write_text(_with_probe(f"<!DOCTYPE html><html><head></head><body>{body}</body></html>"))
    proc = _run(exe, tmp_path, "bad", "--dump-dom", page.resolve().as_uri())
    errors = console_errors(proc.stderr, proc.stdout)
    joined = "\n".join(errors)
    for needle in ("deliberate console.error", "Uncaught", "deliberate throw", "deliberate rejection"):
        assert needle in joined, (needle, errors)
    assert any(e.startswith("(DOM)") for e in errors)


#: records milestones in ms since navigation (performance.now) on <html>: first contentful paint, DOMContentLoaded,
#: and when every figure outside a <details> has been drawn (plotly's .main-svg in each graph div)
TIMING_PROBE = (
    "<script>(function(){var r=document.documentElement;"
    "function at(k){r.setAttribute('data-'+k,performance.now().toFixed(0));}"
    "new PerformanceObserver(function(l){l.getEntries().forEach(function(e){if(e.name==='first-contentful-paint')"
    "r.setAttribute('data-fcp',e.startTime.toFixed(0));});}).observe({type:'paint',buffered:true});"
    "document.addEventListener('DOMContentLoaded',function(){at('dcl');"
    "var t=setInterval(function(){var g=[].filter.call(document.querySelectorAll('.plotly-graph-div'),"
    "function(d){return !d.closest('details');});if(g.every(function(d){return d.querySelector('.main-svg');})){"
    "at('drawn');clearInterval(t);}},10);});})();</script>"
)


def load_times(page: Path, runs: int = 3) -> list[dict[str, int]]:
    """Milestones (ms) of `runs` fresh loads of the page in headless Chromium at 1400 x 900 (TIMING_PROBE)."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, SKIP_MESSAGE
    import tempfile

    text = page.read_text(encoding="utf-8")
    head = text.index("<head>") + len("<head>")
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        probed = Path(tmp) / "timed.html"
        probed.write_text(text[:head] + TIMING_PROBE + text[head:], encoding="utf-8")
        for k in range(runs):
            proc = subprocess.run(
                [
                    exe,
                    *FLAGS,
                    f"--user-data-dir={tmp}/profile-{k}",
                    "--virtual-time-budget=10000",
                    f"--window-size={SCREEN[0]},{SCREEN[1]}",
                    "--dump-dom",
                    probed.as_uri(),
                ],
                capture_output=True,
                text=True,
                timeout=120,
            )
            out.append({m: int(v) for m, v in re.findall(r'data-(fcp|dcl|drawn)="(\d+)"', proc.stdout[:2000])})
    return out


if __name__ == "__main__":  # python -m tests.integration.test_report_browser PAGE.html ...: the load times of pages
    import sys

    for arg in sys.argv[1:]:
        print(arg, os.path.getsize(arg), "bytes", load_times(Path(arg)))
