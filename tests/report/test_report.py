"""The presentation layer (report/) and the torque metrics (learning/metrics.py): torque convention,
correlation, markdown tables, figures and the one offline page."""

from __future__ import annotations

import base64
import gzip
import json
import math
import re

import numpy as np
import plotly.graph_objects as go
import pytest
from scipy.spatial.transform import Rotation

from learning import metrics as M
from physics.socp import grasp_matrix
from report import figures as F
from report import html as H
from report import tables as T

IDENTITY = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def _pose(xyz, rotvec) -> np.ndarray:
    return np.concatenate([xyz, Rotation.from_rotvec(rotvec).as_quat()])  # xyzw


# --------------------------------------------------------------------------------------------- torque


def test_torque_identity_pose_is_r_cross_f() -> None:
    # a unit force along +x at (0, 0, 0.1): r x f = (0, 0.1, 0)
    tau = M.torque_from_forces(np.array([[[0.0, 0.0, 0.1]]]), np.array([[[1.0, 0.0, 0.0]]]), IDENTITY[None])
    np.testing.assert_allclose(tau, [[0.0, 0.1, 0.0]], atol=1e-15)


def test_torque_about_the_gripper_origin_in_g() -> None:
    # gripper at (1, 2, 3) rotated +90° about z: G's x is world y, G's y is world -x
    pose = _pose([1.0, 2.0, 3.0], [0.0, 0.0, math.pi / 2])
    point = np.array([1.0, 2.0, 3.1])  # 0.1 above the origin: r_G = (0, 0, 0.1)
    force = np.array([0.0, 1.0, 0.0])  # world +y = G +x
    tau = M.torque_from_forces(point[None, None], force[None, None], pose[None])
    # in G: r x f = (0, 0, 0.1) x (1, 0, 0) = (0, 0.1, 0)
    np.testing.assert_allclose(tau[0], [0.0, 0.1, 0.0], atol=1e-12)
    # the world torque (-0.1, 0, 0) rotated into G is the same
    tau_world = np.cross(point - pose[:3], force)
    np.testing.assert_allclose(tau[0], Rotation.from_quat(pose[3:]).inv().apply(tau_world), atol=1e-12)


def test_torque_matches_grasp_matrix_torque_rows() -> None:
    rng = np.random.default_rng(3)
    frames, npts = 4, 9
    pts = rng.normal(scale=0.05, size=(frames, npts, 3)) + [0.4, 0.0, 0.2]
    forces = rng.normal(size=(frames, npts, 3))
    poses = np.stack([_pose(rng.normal(scale=0.1, size=3) + [0.4, 0, 0.3], rng.normal(size=3)) for _ in range(frames)])
    tau = M.torque_from_forces(pts, forces, poses)
    assert tau.shape == (frames, 3)
    for k in range(frames):
        wrench = grasp_matrix(pts[k], poses[k]) @ forces[k].ravel()
        np.testing.assert_allclose(tau[k], wrench[3:], rtol=1e-10, atol=1e-12)
    # one frame without the leading axis
    np.testing.assert_allclose(M.torque_from_forces(pts[0], forces[0], poses[0]), tau[0])


def test_torque_tolerates_unnormalized_float32_quaternions() -> None:
    pose = _pose([0.1, 0.0, 0.2], [0.2, -0.4, 1.0])
    drifted = pose.copy()
    drifted[3:] *= 1.001
    pts = np.array([[[0.12, 0.03, 0.1], [0.05, -0.02, 0.15]]])
    f = np.array([[[0.0, 0.5, 2.0], [1.0, 0.0, -0.3]]])
    np.testing.assert_allclose(
        M.torque_from_forces(pts, f, drifted[None].astype(np.float32)),
        M.torque_from_forces(pts, f, pose[None]),
        rtol=1e-6,
        atol=1e-8,
    )


def test_torque_rejects_mismatched_shapes() -> None:
    with pytest.raises(ValueError):
        M.torque_from_forces(np.zeros((2, 5, 3)), np.zeros((2, 4, 3)), np.tile(IDENTITY, (2, 1)))
    with pytest.raises(ValueError):
        M.torque_from_forces(np.zeros((2, 5, 3)), np.zeros((2, 5, 3)), np.tile(IDENTITY, (3, 1)))


# --------------------------------------------------------------------------------------------- correlation


def test_correlation_of_identical_series_is_one() -> None:
    x = np.random.default_rng(0).normal(size=(30, 3))
    assert M.torque_correlation(x, x) == pytest.approx(1.0)
    assert M.torque_correlation(x, -x) == pytest.approx(-1.0)
    assert M.torque_correlation(x, 2.0 * x + 0.3) == pytest.approx(1.0)


def test_correlation_matches_numpy_and_drops_non_finite() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    assert M.torque_correlation(a, b) == pytest.approx(np.corrcoef(a.ravel(), b.ravel())[0, 1])
    a2 = a.copy()
    a2[4, 1] = np.nan
    keep = np.isfinite(a2.ravel())
    assert M.torque_correlation(a2, b) == pytest.approx(np.corrcoef(a2.ravel()[keep], b.ravel()[keep])[0, 1])


def test_correlation_undefined_cases_are_nan() -> None:
    assert math.isnan(M.torque_correlation(np.ones((5, 3)), np.random.default_rng(0).normal(size=(5, 3))))
    assert math.isnan(M.torque_correlation(np.zeros((0, 3)), np.zeros((0, 3))))
    with pytest.raises(ValueError):
        M.torque_correlation(np.zeros((4, 3)), np.zeros((5, 3)))


def test_torque_figure_one_trace_per_variant_with_r_in_legend() -> None:
    rng = np.random.default_rng(2)
    ref = rng.normal(size=(12, 3))
    fig = F.torque_figure({"aligned": (ref, ref), "sim-only": (rng.normal(size=(12, 3)), ref)})
    names = [t.name for t in fig.data]
    assert names[0] == "aligned (r = 1.000)"
    assert names[1].startswith("sim-only (r = ")
    assert names[2] == "y = x"
    assert len(fig.data[0].x) == 36
    np.testing.assert_array_equal(fig.data[0].x, ref.ravel())


# --------------------------------------------------------------------------------------------- figures


def _frame(n: int = 64, seed: int = 0):
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-0.04, 0.04, n), rng.uniform(0.0, 0.1, n), np.zeros(n)]
    c = rng.uniform(size=n)
    f = np.zeros((n, 3))
    f[:5] = [0.0, 0.2, 0.5]
    f[5] = [0.001, 0.0, 0.0]  # below the 5 mN threshold: no arrow
    return pts, c, f


def test_contact_view_two_scenes_fixed_colour_scale_and_cones() -> None:
    pts, c, f = _frame()
    fig = F.contact_view(pts, c, f, c, 2 * f, "scraper frame 0")
    scatters = [t for t in fig.data if isinstance(t, go.Scatter3d) and t.mode == "markers"]
    cones = [t for t in fig.data if isinstance(t, go.Cone)]
    assert [t.scene for t in scatters] == ["scene", "scene2"]
    for t in scatters:
        assert (t.marker.cmin, t.marker.cmax) == (0.0, 1.0)
        np.testing.assert_array_equal(t.marker.color, c)
    assert [t.scene for t in cones] == ["scene", "scene2"]
    assert [len(t.x) for t in cones] == [5, 5]  # the sub-threshold force has none
    # same metres per newton on both sides: ground truth forces are twice as long
    pred_len = np.linalg.norm(np.c_[cones[0].u, cones[0].v, cones[0].w], axis=1)
    gt_len = np.linalg.norm(np.c_[cones[1].u, cones[1].v, cones[1].w], axis=1)
    np.testing.assert_allclose(gt_len, 2 * pred_len)
    # equal aspect: aspect ratios proportional to the (shared) ranges
    for scene in (fig.layout.scene, fig.layout.scene2):
        spans = np.array([np.diff(ax.range)[0] for ax in (scene.xaxis, scene.yaxis, scene.zaxis)])
        ratio = np.array([scene.aspectratio.x, scene.aspectratio.y, scene.aspectratio.z])
        np.testing.assert_allclose(ratio, spans / spans.max())
    assert fig.layout.scene.xaxis.range == fig.layout.scene2.xaxis.range


def test_contact_view_without_forces_has_no_cones() -> None:
    pts, c, _ = _frame()
    fig = F.contact_view(pts, c, np.zeros_like(pts), c, np.zeros_like(pts), "empty")
    assert not any(isinstance(t, go.Cone) for t in fig.data)
    H.figure_div(fig)  # serializable


def test_curves_figure_concatenates_stages_and_skips_missing_val() -> None:
    sim = [{"epoch": e, "stage": "sim", "train_loss": 1.0 / (e + 1), "val_loss": 1.5 / (e + 1)} for e in range(3)]
    real = [{"epoch": e, "stage": "real", "train_loss": 0.2, "val_loss": float("nan")} for e in range(2)]
    fig = F.curves_figure({"aligned": sim + real, "real-only": real})
    names = [t.name for t in fig.data]
    assert names == ["aligned train", "aligned val", "real-only train"]
    assert list(fig.data[0].x) == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert list(fig.data[2].x) == [0.0, 1.0]


# --------------------------------------------------------------------------------------------- markdown

TABLES_MD = """# Sim test

Aggregate F1 at c ≥ 0.5; `force MSE` in N².

| Model | F1 Score | Force MSE |
|:------|---------:|:---------:|
| NCF | 0.043 | N/A |
| **aligned** | 0.587 [0.55, 0.62] | 0.0147 |
| a \\| b | 1 |

## Real
Model | F1
--- | ---
Sim-Only | 0.002
"""


def test_split_row_and_escaped_pipes() -> None:
    assert H.split_row("| a | b |c|") == ["a", "b", "c"]
    assert H.split_row("a | b") == ["a", "b"]
    assert H.split_row("| x \\| y | z |") == ["x | y", "z"]


def test_parse_pipe_table_rows_cells_alignment() -> None:
    lines = TABLES_MD.splitlines()[4:9]
    header, aligns, rows = H.parse_pipe_table(lines)
    assert header == ["Model", "F1 Score", "Force MSE"]
    assert aligns == ["left", "right", "center"]
    assert rows == [
        ["NCF", "0.043", "N/A"],
        ["**aligned**", "0.587 [0.55, 0.62]", "0.0147"],
        ["a | b", "1", ""],  # short rows are padded to the header's width
    ]
    with pytest.raises(ValueError):
        H.parse_pipe_table(["| a |", "| b |"])


def test_markdown_to_html_tables_headings_paragraphs() -> None:
    out = H.markdown_to_html(TABLES_MD)
    assert out.count("<table>") == 2
    assert "<h3>Sim test</h3>" in out and "<h4>Real</h4>" in out
    assert "<p>Aggregate F1 at c ≥ 0.5; <code>force MSE</code> in N².</p>" in out
    first = out[out.index("<table>") : out.index("</table>")]
    assert first.count("<tr>") == 4  # header + 3 body rows
    assert re.findall(r"<th[^>]*>([^<]*)</th>", first) == ["Model", "F1 Score", "Force MSE"]
    assert '<td style="text-align:right">0.043</td>' in first
    assert "<strong>aligned</strong>" in first
    assert '<td style="text-align:left">a | b</td>' in first
    second = out[out.rindex("<table>") :]
    assert "<td>Sim-Only</td>" in second and '<td class="num">0.002</td>' in second


def test_markdown_escapes_html() -> None:
    out = H.markdown_to_html("| a |\n|---|\n| <script>x</script> |\n")
    assert "<script>" not in out and "&lt;script&gt;" in out


# --------------------------------------------------------------------------------------------- page


def _no_external_refs(page: str) -> None:
    text = page.replace(H.plotly_js(), "")  # the bundle's own text mentions URLs; it references none
    low = text.lower()
    for bad in ('src="http', "src='http", 'href="http', "href='http", 'src="//', 'href="//', "<link"):
        assert bad not in low, bad
    assert re.search(r"<script[^>]*\bsrc=", low) is None


FIRST = '<p id="the-answer">42</p>'


@pytest.fixture(scope="module")
def page() -> str:
    pts, c, f = _frame()
    ref = np.random.default_rng(0).normal(size=(10, 3))
    chapters = [
        H.Chapter(
            "results",
            "Results",
            "Does it work?",
            (
                ("Torque vs tactile wrench", H.report_figure(F.torque_figure({"aligned": (ref * 1.1, ref)}))),
                ("Scraper frame 0", H.report_figure(F.contact_view(pts, c, f, c, f, "scraper"))),
            ),
        ),
        H.Chapter(
            "diagnosis",
            "Diagnosis <&>",
            "What is missing?",
            (
                (
                    "Curves",
                    H.report_figure(
                        F.curves_figure({"aligned": [{"epoch": 0, "stage": "sim", "train_loss": 1.0, "val_loss": 1.2}]})
                    ),
                ),
                ("Diagnose", "<p>not yet</p>"),
            ),
        ),
        H.Chapter(
            "tables",
            "Tables",
            "All of it.",
            tuple(
                H.folded_markdown(
                    "Intro.\n\n" + TABLES_MD.replace("# Sim test", "### Sim test").replace("## Real", "### Real")
                )
            ),
            folded=True,
        ),
    ]
    return H.render_report("SCF <report>", FIRST, chapters)


def test_render_report_structure(page: str) -> None:
    assert page.startswith("<!DOCTYPE html>")
    assert "<title>SCF &lt;report&gt;</title>" in page
    # the table of contents names every chapter, in order, and each target exists
    toc = page[page.index('<nav id="toc">') : page.index("</nav>")]
    assert re.findall(r'href="#([^"]+)"', toc) == ["answer", "results", "diagnosis", "tables"]
    for target in ("answer", "results", "diagnosis", "tables"):
        assert page.count(f'id="{target}"') == 1
    assert "2. Diagnosis &lt;&amp;&gt;</a>" in toc and "<h2>Diagnosis &lt;&amp;&gt;</h2>" in page
    # the answer comes first, before every chapter
    assert page.index(FIRST) < page.index('<section id="results"')
    for h in ("Torque vs tactile wrench", "Scraper frame 0", "Curves", "Diagnose"):
        assert f"<h3>{h}</h3>" in page
    # a folded chapter: one closed <details> per table section, the text before the first table its own
    assert page.count("<details") == 3 and "<summary><h3>About these tables</h3></summary>\n<p>Intro.</p>" in page
    assert "<summary><h3>Sim test</h3></summary>" in page and "<summary><h3>Real</h3></summary>" in page
    assert page.count("<table>") == 2
    assert page.count('class="plotly-graph-div"') == 3


def test_render_report_embeds_plotly_once_gzipped(page: str) -> None:
    bundle = H.plotly_js()
    assert bundle[:200] not in page  # not as it is: 4.8 MB
    payload = re.findall(r'<script type="application/octet-stream" id="plotly-gz">([^<]*)</script>', page)
    assert len(payload) == 1 and gzip.decompress(base64.b64decode(payload[0])).decode() == bundle
    assert len(page) < 0.45 * len(bundle)
    # the bundle, the loader, one non-executed spec per figure; the content before the bundle
    assert page.count("<script") == 2 + 3
    assert page.count('<script type="application/json" class="plotly-spec"') == 3
    assert page.index("</section>") < page.index('id="plotly-gz"') < page.index("</body>")


def test_report_figure_spec_is_light_json_and_deterministic() -> None:
    pts, c, f = _frame()
    fig = F.contact_view(pts, c, f, c, f, "x </script> y")
    a, b = H.report_figure(fig), H.report_figure(fig)
    assert a == b and 'id="fig-' in a and H.report_figure(fig, div_id="mine").count('id="mine"') == 1
    text = re.search(r'class="plotly-spec" data-target="[^"]+">(.*)</script></div>$', a, re.S)[1]
    assert "</script" not in text  # escaped inside the JSON
    spec = json.loads(text)
    assert spec["config"] == H.PLOTLY_CONFIG and spec["layout"]["height"] == 560
    marker = spec["data"][0]
    assert marker["type"] == "scatter3d" and marker["marker"]["color"]["dtype"] == "f4"  # float64 shipped as float32
    np.testing.assert_allclose(np.frombuffer(base64.b64decode(marker["marker"]["color"]["bdata"]), "<f4"), c, rtol=1e-6)
    assert set(spec["layout"]["template"]["data"]) <= {"scatter3d", "cone"}  # the template's other types dropped
    assert len(a) < 0.6 * len(fig.to_json())


def test_folded_markdown_cuts_at_table_headings() -> None:
    got = H.folded_markdown("intro text\n\n### A\n\n| x |\n|---|\n| 1 |\n\n### B\n\nnothing\n")
    assert [h for h, _ in got] == ["About these tables", "A", "B"]
    assert got[1][1].count("<table>") == 1 and got[2][1] == "<p>nothing</p>"
    assert [h for h, _ in H.folded_markdown("### only\n| x |\n|---|\n")] == ["only"]


def test_standalone_html_is_offline(page: str) -> None:
    pts, c, f = _frame()
    out = H.standalone_html(F.contact_view(pts, c, f, c, f, "crayon"), "Crayon frame 2")
    assert out.count(H.plotly_js()) == 1 and "<title>Crayon frame 2</title>" in out
    _no_external_refs(out)


def test_figure_div_is_deterministic_and_has_no_bundle() -> None:
    pts, c, f = _frame()
    a = H.figure_div(F.contact_view(pts, c, f, c, f, "x"))
    b = H.figure_div(F.contact_view(pts, c, f, c, f, "x"))
    assert a == b
    assert H.plotly_js()[:200] not in a
    assert 'id="fig-' in a
    assert H.figure_div(F.contact_view(pts, c, f, c, f, "x"), div_id="mine").count('id="mine"') == 1


# --------------------------------------------------------------------------------------------- evaluation tables

NAN = float("nan")


def _entry(value, lo, hi, diff=NAN, diff_lo=NAN, diff_hi=NAN, p=NAN) -> dict:
    return {"value": value, "lo": lo, "hi": hi, "diff": diff, "diff_lo": diff_lo, "diff_hi": diff_hi, "p": p}


def _results() -> dict:
    return {
        "aligned": {"f1": _entry(0.6, 0.55, 0.65), "force_mse": _entry(0.02, 0.01, 0.03)},
        "twin": {
            "f1": _entry(0.6, 0.55, 0.65, 0.0, 0.0, 0.0, 1.0),
            "force_mse": _entry(0.02, 0.01, 0.03, 0.0, 0.0, 0.0, 1.0),
        },
        "worse": {
            "f1": _entry(0.4, 0.35, 0.45, -0.2, -0.25, -0.15, 0.0),
            "force_mse": _entry(0.05, 0.04, 0.06, 0.03, 0.02, 0.04, 0.004),
        },
        "no-prob": {"f1": _entry(NAN, NAN, NAN), "force_mse": _entry(0.03, 0.02, 0.04, 0.01, -0.001, 0.02, 0.08)},
    }


def test_eval_table_values_differences_and_n_a() -> None:
    lines = T.eval_table(
        "Table I · sim",
        _results(),
        ("f1", "force_mse"),
        "aligned",
        1000,
        labels={"twin": "twin †"},
        notes=["† a footnote"],
    )
    md = "\n".join(lines)
    assert lines[0] == "### Table I · sim"
    assert "| aligned | 0.600 [0.550, 0.650] | 0.020 [0.010, 0.030] |" in lines
    assert "| no-prob | n/a | 0.030 [0.020, 0.040] |" in lines  # not a score of an untrained head
    assert "| variant | Δ f1 vs aligned [interval], p | Δ force_mse vs aligned [interval], p |" in lines
    # identical models: difference 0, interval [0, 0], p = 1 (not 0.000)
    assert "| twin † | +0.000 [+0.000, +0.000] (p = 1.000) | +0.000 [+0.000, +0.000] (p = 1.000) |" in lines
    # a p of 0 over 1000 draws is below the bootstrap's resolution, not zero
    assert "| worse | -0.200 [-0.250, -0.150] (p < 0.001) | +0.030 [+0.020, +0.040] (p = 0.004) |" in lines
    assert "| no-prob | n/a | +0.010 [-0.001, +0.020] (p = 0.080) |" in lines
    assert md.count("| aligned |") == 1  # the reference is not compared with itself
    assert lines[-2:] == ["† a footnote", ""]
    html_ = H.markdown_to_html(md)
    assert html_.count("<table>") == 2 and "† a footnote" in html_
    assert '<td class="num">n/a</td>' in html_  # right-aligned with the numbers
    assert '<td class="num">-0.200 [-0.250, -0.150] (p &lt; 0.001)</td>' in html_


def test_eval_table_without_the_reference_has_no_paired_table() -> None:
    res = {k: v for k, v in _results().items() if k != "aligned"}
    md = "\n".join(T.eval_table("t", res, ("f1",), "aligned", 100))
    assert md.count("|---|---|") == 1 and "vs aligned" not in md  # one table


def test_threshold_notes_name_each_threshold_and_explain_the_marks() -> None:
    header, labels, notes = T.threshold_notes(
        {"aligned": (0.4123, True), "old": (0.5, False), "no-prob": (None, False)}
    )
    assert (
        header
        == "Decision threshold of f1_cal per variant: aligned 0.412, old 0.500 †, no-prob n/a (no probability head)."
    )
    assert labels == {"old": "old †"}
    assert len(notes) == 2 and notes[0].startswith("† no `threshold` in the model's config.json")
    assert notes[1] == "n/a for no-prob: no probability head is trained, so no F1 is scored."
    header, labels, notes = T.threshold_notes({"aligned": (0.3, True)})
    assert "†" not in header and labels == {} and notes == []
    # a head holding its chosen thresholds folded behind 0.5 says which; an unfolded or fallback one does not
    header, _, _ = T.threshold_notes(
        {"aligned": (0.5, True), "bce": (0.3, True), "old": (0.5, False)},
        {"aligned": (0.4166, 0.43, 0.391), "bce": (0.3,), "old": (0.2,)},
    )
    assert header == (
        "Decision threshold of f1_cal per variant: aligned 0.500 (folded: 0.417, 0.430, 0.391 chosen), bce 0.300,"
        " old 0.500 †."
    )


def test_semantic_table_rows_per_part_and_n_a_where_unmeasured() -> None:
    m = {
        "sim_held_out": {"tools": 6, "miou": 0.9, "crayon": {"body": 0.98, "tip": 0.75, "miou": 0.865}},
        "measured": {"tools": 5, "available": False, "miou": None},
    }
    rows = T.semantic_table(m)
    assert rows[0] == "| category | part | held-out sim tools (6) | measured tools (5) |"
    assert "| all | **mIoU** | 0.900 | n/a |" in rows and "| crayon | tip | 0.750 | n/a |" in rows
    assert "| crayon | **mIoU** | 0.865 | n/a |" in rows and not any("tools |" in r for r in rows[2:])


def test_crayon_side_table_percentages_intervals_and_p() -> None:
    rate = {"correct": 19, "accuracy": 0.95, "ci_lo": 0.763869, "ci_hi": 0.991119}
    base = {"correct": 12, "accuracy": 0.6, "ci_lo": 0.386582, "ci_hi": 0.781193}
    rows = T.crayon_side_table(
        {"seen": {"trials": 20, "semantic": rate, "baseline": base, "fisher_p": 0.019656, "field_rule": rate}}
    )
    assert rows[2] == (
        "| held-out crayons (seen tip shapes) | 20 | 95.0 % [76.4, 99.1] | 60.0 % [38.7, 78.1] | 0.020 "
        "| 95.0 % [76.4, 99.1] |"
    )
    assert len(rows) == 4  # header, separator, the one split present, a blank line
