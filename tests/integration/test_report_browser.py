"""The report page in a real browser: Debian's headless Chromium loads a page built by render_report
(a table, a 3-D contact view, training curves) from file://, offline, with no console errors; the tables
and the rendered plotly graphs are in the DOM; a screenshot is saved.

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


def _report_page() -> str:
    rng = np.random.default_rng(0)
    n = 200
    pts = np.c_[rng.uniform(-0.04, 0.04, n), rng.uniform(0.0, 0.1, n), rng.uniform(-0.002, 0.002, n)]
    edge = pts[:, 1] < 0.01
    c = np.clip(np.where(edge, 0.9, 0.05) + 0.05 * rng.uniform(size=n), 0.0, 1.0)
    f = np.zeros((n, 3))
    f[edge] = [0.0, 0.3, 0.5]
    curves = {
        v: [{"epoch": e, "stage": "sim", "train_loss": s / (e + 1), "val_loss": 1.2 * s / (e + 1)} for e in range(4)]
        + [{"epoch": e, "stage": "real", "train_loss": 0.2 * s, "val_loss": 0.25 * s} for e in range(2)]
        for v, s in (("aligned", 1.0), ("sim-only", 1.3))
    }
    tables = (
        "| Model | F1 Score | Force MSE |\n|:--|--:|--:|\n"
        "| aligned | 0.534 | 0.0254 |\n| sim-only | 0.002 | 0.0435 |\n"
    )
    sections = [
        ("Scraper, frame 3", H.figure_div(F.contact_view(pts, c, f, np.clip(c - 0.1, 0, 1), 1.2 * f, "scraper"))),
        ("Training curves", H.figure_div(F.curves_figure(curves))),
    ]
    return H.render_report("SCF report (browser test)", sections, tables)


@pytest.mark.timeout(120)
def test_report_page_in_headless_chromium(tmp_path: Path) -> None:
    exe = _chromium()
    page = tmp_path / "index.html"
    page.write_text(_with_probe(_report_page()), encoding="utf-8")
    url = page.resolve().as_uri()

    proc = _run(exe, tmp_path, "dom", "--dump-dom", url)
    dom = proc.stdout
    (tmp_path / "dom.html").write_text(dom)
    assert "<table>" in dom and "<td style=\"text-align:left\">aligned</td>" in dom
    # plotly ran: newPlot adds js-plotly-plot to the graph div and builds the plot container
    assert re.search(r'class="plotly-graph-div js-plotly-plot"', dom), "plotly did not render a graph div"
    assert dom.count('class="plot-container plotly"') == 2
    assert "WebGL is not supported" not in dom.replace(H.plotly_js(), "")
    assert console_errors(proc.stderr, dom) == []

    shot = tmp_path / "shot.png"
    proc = _run(exe, tmp_path, "shot", f"--screenshot={shot}", "--window-size=1200,900", url)
    assert shot.exists() and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert shot.stat().st_size > 20_000, shot.stat().st_size  # a blank 1200x900 page is ~5 kB
    assert console_errors(proc.stderr) == []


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
