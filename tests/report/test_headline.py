"""The report's first screen (report/headline.py) and its static frame (report/frame_svg.py)."""

from __future__ import annotations

import re

import numpy as np
import plotly.io as pio
import pytest

from learning.orderings import PAPER_TABLES
from report import figures as F
from report import frame_svg as S
from report import headline as Hd

VARIANTS = ("aligned", "sim-only", "no-prob", "bce")


def _metrics() -> dict:
    m: dict = {}
    for split, suffix in (("sim", ""), ("real_scraper", "_oracle"), ("real_crayon", "_oracle")):
        for k, v in enumerate(VARIANTS):
            m[f"{split}.{v}.f1{suffix}"] = None if v == "no-prob" else 0.8 - 0.1 * k
            m[f"{split}.{v}.force_nmse{suffix}"] = 0.3 + 0.1 * k
            if suffix:  # the pseudo-GT scores sit beside the oracle's: the headline must not read them
                m[f"{split}.{v}.f1"] = 0.01
    m.update(
        {
            "orderings.aligned_vs_sim_only_scraper.holds": 1.0,
            "orderings.aligned_vs_sim_only_scraper.effect": 0.1,
            "orderings.aligned_vs_sim_only_scraper.effect_lo": 0.05,
            "orderings.aligned_vs_sim_only_scraper.effect_hi": 0.2,
            "orderings.focal_vs_bce_sim.holds": 0.0,
            "orderings.focal_vs_bce_sim.effect": -0.02,
            "orderings.focal_vs_bce_sim.effect_lo": -0.1,
            "orderings.focal_vs_bce_sim.effect_hi": 0.05,
            "orderings.no_prob_force_sim.holds": None,
            "orderings.ncf_worst_sim_vs_aligned.holds": 1.0,
            "orderings.ncf_worst_sim_vs_bce.holds": 0.0,
        }
    )
    return m


def _cells(table: str) -> list[list[str]]:
    body = table[table.index("<tbody>") :]
    return [re.findall(r"<td[^>]*>([^<]*)</td>", row) for row in re.findall(r"<tr>(.*?)</tr>", body)]


def test_headline_table_ours_against_the_truth_beside_the_seeds() -> None:
    table = Hd.headline_table(_metrics(), VARIANTS)
    rows = {r[0]: r[1:] for r in _cells(table)}
    # per split: F1, the paper's F1, nMSE, the paper's MSE (N²)
    assert rows["aligned"] == [
        "0.80",
        "—",
        "0.30",
        "—",
        "0.80",
        "0.534",
        "0.30",
        "0.0254",
        "0.80",
        "0.657",
        "0.30",
        "0.0085",
    ]
    assert rows["sim-only"][:4] == ["0.70", "0.587", "0.40", "0.0147"] and rows["sim-only"][5] == "0.002"
    assert rows["no-prob"][:4] == ["n/a", "n/a", "0.50", "0.0158"]  # no head: no F1, here or in the paper
    assert rows["bce"][4:8] == ["0.50", "—", "0.60", "—"]  # the paper's Table II has no BCE row
    assert "vs oracle" in table and table.count('<th colspan="4">') == 3
    # the best of ours per column is bold: the highest F1, the lowest nMSE
    assert table.count('class="num best"') == 6
    assert PAPER_TABLES["real_scraper"]["aligned"].f1 == 0.534  # the cell above is the paper's, not a copy


def test_headline_uses_the_pseudo_gt_without_an_oracle() -> None:
    m = {k: v for k, v in _metrics().items() if not k.endswith("_oracle")}
    table = Hd.headline_table(m, VARIANTS)
    assert "vs oracle" not in table and _cells(table)[0][5] == "0.01"


def test_orderings_summary_counts_and_groups() -> None:
    html_, holds, judged = Hd.orderings_summary(_metrics())
    assert (holds, judged) == (2, 4)  # the n/a one is not judged; NCF counts once per variant
    items = re.findall(r"<li>(.*?)</li>", html_)
    assert len(items) == 4
    assert items[0].startswith(
        '<span class="holds">holds</span> aligned ≫ sim-only on real scrapers (+0.10 [+0.05, +0.20])'
    )
    assert items[1].startswith('<span class="fails">fails</span> focal &gt; BCE on sim F1 (-0.02 [-0.10, +0.05])')
    assert items[2] == '<span class="na">n/a</span> no-prob: worse force error than the focal model (sim)'
    assert items[3] == ('<span class="fails">fails</span> NCF worst on sim F1 (against 1 of 2: aligned ✓, bce ✗)')


DIAGNOSIS = {
    "heldout_rmse": {"model": 20e-6, "noise_floor": 8e-6, "final": 10e-6},
    "accepted": ["viscoelastic"],
    "ambiguous": [],
    "unexplained": {"flag": True, "covariates": ["speed"]},
    "model": [],
    "steps": [{"added": None, "heldout_rmse": 20e-6}, {"added": "viscoelastic", "heldout_rmse": 10e-6}],
    "rest": {"remedy": {"train.rest": True}, "applied": False},
}


def test_diagnose_sentence_names_the_effect_and_the_error_per_step() -> None:
    s = Hd.diagnose_sentence(DIAGNOSIS)
    assert "misses <b>viscoelastic</b>" in s and "from 20.0 µm to 10.0 µm" in s and "noise floor of 8.0 µm" in s
    assert "per step: model 20.0 µm → viscoelastic 10.0 µm" in s and "carried by speed" in s
    none = {**DIAGNOSIS, "accepted": [], "unexplained": {"flag": False}}
    assert "no library effect lowers the held-out marker error (20.0 µm)" in Hd.diagnose_sentence(none)
    rows = [
        {"step": "base", "rmse": {"model": 20e-6}, "real_scraper": {"sim-only": {"f1": 0.1}}},
        {"step": "visco", "rmse": {"model": 10e-6}, "real_scraper": {"sim-only": {"f1": 0.4}}},
    ]
    assert (
        "The loop</b> (loop.json): base 20.0 µm → visco 10.0 µm; sim-only's real-scraper F1 0.10 → 0.40."
        in Hd.diagnose_sentence(DIAGNOSIS, rows)
    )


def test_next_commands_follow_the_diagnosis() -> None:
    assert Hd.next_commands(DIAGNOSIS) == [
        "scf effects add viscoelastic",
        "scf effects remedies --apply",
        "scf run",
        "scf loop record NAME",
    ]
    done = {**DIAGNOSIS, "model": [{"name": "viscoelastic"}], "rest": {"remedy": {"train.rest": True}, "applied": True}}
    assert Hd.next_commands(done) == ["scf loop show"]
    assert "<code>scf loop show</code>" in Hd.next_html(done)


# --------------------------------------------------------------------------------------------- the static frame


def _cloud(n: int = 60):
    rng = np.random.default_rng(1)
    # a blade 8 cm wide along the world's y, 2 mm thick along x, 10 cm tall
    pts = np.c_[rng.uniform(-0.001, 0.001, n), rng.uniform(-0.04, 0.04, n), rng.uniform(0.0, 0.1, n)]
    c = (pts[:, 2] < 0.01).astype(float)
    f = np.zeros((n, 3))
    f[c > 0] = [0.0, 0.1, 0.5]
    return pts, c, f


def test_side_axis_is_the_widest_horizontal_direction() -> None:
    pts, _, _ = _cloud()
    np.testing.assert_allclose(np.abs(S.side_axis(pts)), [0.0, 1.0, 0.0], atol=0.05)


def test_frame_svg_panels_points_arrows_and_one_scale() -> None:
    pts, c, f = _cloud()
    arrows = S.force_arrows(pts, [f, 0.5 * f, np.zeros_like(f)])
    assert [len(a) for a in arrows] == [int(c.sum()), int(c.sum()), 0]
    np.testing.assert_allclose(
        np.linalg.norm(arrows[1][:, 1] - arrows[1][:, 0], axis=1) * 2,
        np.linalg.norm(arrows[0][:, 1] - arrows[0][:, 0], axis=1),
    )  # the same N per metre
    svg = S.frame_svg(
        pts,
        [
            S.Panel("aligned", c, arrows[0], "F1 1.00"),
            S.Panel("sim-only", 0 * c, arrows[1]),
            S.Panel("truth <", c, arrows[2]),
        ],
        table_z=0.0,
        svg_id="f",
        label="a frame",
    )
    assert svg.startswith("<svg") and svg.endswith("</svg>") and 'id="f"' in svg and 'aria-label="a frame"' in svg
    assert svg.count("<circle") == 3 * len(pts) and svg.count("<line x1=") == 2 * int(c.sum()) + 3  # + 3 tables
    assert "truth &lt;" in svg and "F1 1.00" in svg
    assert S.viridis(np.array([0.0, 1.0, np.nan])) == ["#440154", "#fde725", "#440154"]
    with pytest.raises(ValueError, match="one value per point"):
        S.frame_svg(pts, [S.Panel("x", c[:-1], arrows[0])])


def test_panels_of_a_contact_view_read_back_from_json() -> None:
    pts, c, f = _cloud()
    fig = pio.from_json(F.contact_view(pts, c, f, 0.5 * c, 2 * f, "t").to_json())
    points, panels = S.panels_of_contact_view(fig)
    np.testing.assert_allclose(points, pts)
    assert [p.title for p in panels] == ["prediction", "ground truth"]
    np.testing.assert_allclose(panels[1].prob, 0.5 * c)
    assert [len(p.arrows) for p in panels] == [int(c.sum())] * 2
    np.testing.assert_allclose(panels[0].arrows[:, 0], pts[c > 0])  # arrows start at the points they act on


def test_a_lowest_error_group_names_the_variants_it_is_against() -> None:
    from learning.orderings import ORDERINGS

    group = tuple(o for o in ORDERINGS if o.key.startswith("real_only_force_lowest_scraper_vs_"))
    metrics = {f"orderings.{o.key}.holds": float(o.worse != "aligned") for o in group}
    html_, holds, judged = Hd.orderings_summary(metrics, group)
    assert (holds, judged) == (3, 4)
    assert (
        "real-only&#x27;s real-scraper force error the lowest (against 3 of 4: aligned ✗, sim-only ✓, no-tactile ✓, "
        "no-prob ✓)" in html_
    )
