"""The near-surface split: clearance of clouds above planes with known answers, the band's edge, and an
evaluation where a model is right only where the geometry decides."""

from __future__ import annotations

import numpy as np
import pytest

from learning.evaluation import frame_scores
from learning.near_surface import (
    SUBSETS,
    contact_rates,
    near_surface_mask,
    plane_clearance,
    sdf_clearance,
    surface_metrics,
    table_clearance,
)
from report.tables import near_surface_table


def _cloud_above(origin: np.ndarray, normal: np.ndarray, heights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Points at the given signed heights above the plane, scattered along it (P, 3)."""
    n = normal / np.linalg.norm(normal)
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    a, b = rng.uniform(-0.1, 0.1, (2, len(heights)))
    return origin + a[:, None] * u + b[:, None] * v + heights[:, None] * n


def test_the_clearance_above_a_level_table_is_the_lowest_point_above_it() -> None:
    rng = np.random.default_rng(0)
    heights = np.array([[0.004, 0.02, 0.011], [-0.002, 0.03, 0.001]])  # frame 1 dips 2 mm below the table
    table_z = np.array([0.02, 0.04])
    points = np.stack(
        [
            _cloud_above(np.array([0.0, 0.0, t]), np.array([0.0, 0.0, 1.0]), h, rng)
            for t, h in zip(table_z, heights, strict=True)
        ]
    )
    np.testing.assert_allclose(table_clearance(points, table_z), [0.004, -0.002], atol=1e-12)
    # one height for every frame: frame 0's points then sit 2 cm higher above a table at z = 0
    np.testing.assert_allclose(table_clearance(points, 0.02), [0.004, 0.018], atol=1e-12)


def test_the_clearance_above_a_tilted_offset_plane_is_measured_along_its_normal() -> None:
    rng = np.random.default_rng(1)
    origin = np.array([0.1, -0.2, 0.3])
    normal = np.array([2.0, 1.0, 2.0])  # not unit length: 3 x (2, 1, 2) / 3
    cloud = _cloud_above(origin, normal, np.array([0.007, 0.05, 0.012, 0.3]), rng)
    assert plane_clearance(cloud[None], origin, normal) == pytest.approx([0.007], abs=1e-12)
    # per frame: the same cloud moved 3 mm along the unit normal, and along the plane (which changes nothing)
    unit = normal / 3.0
    along = np.cross(unit, [0.0, 0.0, 1.0])
    frames = np.stack([cloud, cloud + 0.003 * unit, cloud + 0.05 * along])
    origins = np.stack([origin] * 3)
    np.testing.assert_allclose(plane_clearance(frames, origins, normal), [0.007, 0.010, 0.007], atol=1e-12)
    # flipping the normal measures from the other side: the highest point's depth, negated
    assert plane_clearance(cloud[None], origin, -normal) == pytest.approx([-0.3], abs=1e-12)
    # a level table is the special case of a plane through (0, 0, table_z)
    level = _cloud_above(np.array([0.0, 0.0, 0.01]), np.array([0.0, 0.0, 1.0]), np.array([0.002, 0.009]), rng)
    assert table_clearance(level[None], 0.01) == pytest.approx([0.002], abs=1e-12)


def test_clearance_refuses_what_is_not_a_cloud_or_a_plane() -> None:
    with pytest.raises(ValueError, match=r"points: expected shape \(frames, points >= 1, 3\), found \(4, 3\)"):
        plane_clearance(np.zeros((4, 3)), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="normal: expected a non-zero vector"):
        plane_clearance(np.zeros((1, 4, 3)), np.zeros(3), np.zeros(3))


def test_sdf_clearance_is_the_frame_s_smallest_signed_distance() -> None:
    sdf = np.array([[0.01, -0.001, 0.2], [0.03, 0.02, 0.05]], dtype=np.float32)
    np.testing.assert_allclose(sdf_clearance(sdf), [-0.001, 0.02], rtol=1e-6)


def test_the_band_is_inclusive_on_both_sides_of_the_surface() -> None:
    band = 0.005
    clearance = np.array([band, np.nextafter(band, 1.0), -band, np.nextafter(-band, -1.0), 0.0, 0.0049, -0.03, 0.02])
    assert near_surface_mask(clearance, band).tolist() == [True, False, True, False, True, True, False, False]
    assert near_surface_mask(np.array([0.0, 1e-9]), 0.0).tolist() == [True, False]
    with pytest.raises(ValueError, match="band: expected a length >= 0"):
        near_surface_mask(clearance, -0.001)


# ------------------------------------------------------------------------------- a fixture evaluation
EPISODES, PER, POINTS = 6, 4, 10


def _fixture() -> tuple[dict, np.ndarray, np.ndarray]:
    """Six episodes of four frames; frames 0-1 of each hover near the surface, 2-3 are far. The truth has contact
    at points 0-1 in near frames and nothing in far ones but point 0 in frame 3 (a contact the geometry reveals).
    `aligned` is right everywhere; `no-tactile` is right on far frames and calls the wrong points near the surface
    (with an episode-dependent hit, so the bootstrap has a spread); `no-prob` has no head."""
    episode = np.repeat(np.arange(EPISODES), PER)
    near = np.tile([True, True, False, False], EPISODES)
    truth = np.zeros((len(episode), POINTS))
    truth[near, :2] = 1.0
    truth[~near & (np.arange(len(episode)) % PER == 3), 0] = 1.0
    wrong = truth.copy()
    wrong[near] = 0.0
    wrong[near, 2:4] = 1.0  # the neighbouring points: all false positives and misses
    wrong[near & (episode % 2 == 0), 0] = 1.0  # half the episodes catch one point
    zero = np.zeros((len(episode), POINTS, 3))
    scores = {
        "aligned": frame_scores(truth, truth, zero, zero),
        "no-tactile": frame_scores(wrong, truth, zero, zero),
        "no-prob": frame_scores(None, truth, zero, zero),
    }
    return scores, episode, near


def test_a_model_right_only_where_geometry_decides_scores_high_far_and_low_near() -> None:
    scores, episode, near = _fixture()
    metrics, results = surface_metrics(
        "real_scraper", scores, episode, near, "_oracle", "aligned", 500, np.random.default_rng(0), 0.95
    )
    assert set(results) == set(SUBSETS)
    near_key, far_key = (f"real_scraper.{s}" for s in SUBSETS)
    assert metrics[f"{near_key}.frames"] == 12 and metrics[f"{far_key}.frames"] == 12
    assert metrics[f"{near_key}.episodes"] == EPISODES
    assert metrics[f"{far_key}.no-tactile.f1_oracle"] == 1.0
    # near: 6 TP (point 0 in half the episodes), 24 FP (points 2-3), 18 FN
    assert metrics[f"{near_key}.no-tactile.f1_oracle"] == pytest.approx(2 * 6 / (2 * 6 + 24 + 18))
    assert metrics[f"{near_key}.aligned.f1_oracle"] == 1.0
    # the paired comparison (variant − aligned) on near frames: clearly negative; on far frames: nothing
    diff, lo, hi, p = (metrics[f"{near_key}.no-tactile.f1_oracle.{c}"] for c in ("diff", "diff_lo", "diff_hi", "p"))
    assert diff < -0.7 and lo < hi < 0 and p < 0.01
    assert metrics[f"{far_key}.no-tactile.f1_oracle.diff"] == 0.0 and metrics[f"{far_key}.no-tactile.f1_oracle.p"] == 1
    # the truth, from any variant with a head: 2 of 10 points in every near frame, 1 point in half the far frames
    assert metrics[f"{near_key}.base_rate_oracle"] == pytest.approx(0.2)
    assert metrics[f"{near_key}.contact_frames_oracle"] == 1.0
    assert metrics[f"{far_key}.base_rate_oracle"] == pytest.approx(0.05)
    assert metrics[f"{far_key}.contact_frames_oracle"] == 0.5
    assert np.isnan(metrics[f"{near_key}.no-prob.f1_oracle"]) and "real_scraper.aligned.f1_oracle" not in metrics
    # the summary table states aligned − no-tactile, the stored difference negated, interval ends swapped
    table = "\n".join(
        near_surface_table(
            {**metrics, "near_surface.band": 0.005},
            ["real_scraper"],
            SUBSETS,
            ["aligned", "no-tactile"],
            ("aligned", "no-tactile"),
            500,
        )
    )
    assert "within 5 mm of the surface" in table
    touch = f"+{-diff:.3f} [+{-hi:.3f}, +{-lo:.3f}]"
    assert f"| real_scraper | near-surface | 12 (6) | 0.200 | 1.000 | 1.000 | {1 + diff:.3f} | {touch}" in table
    assert (
        "| real_scraper | far-surface | 12 (6) | 0.050 | 0.500 | 1.000 | 1.000 | +0.000 [+0.000, +0.000] (p = 1.000) |"
        in table
    )


def test_a_subset_without_frames_is_counted_and_not_scored() -> None:
    scores, episode, _ = _fixture()
    metrics, results = surface_metrics(
        "sim", scores, episode, np.zeros(len(episode), dtype=bool), "", "aligned", 50, np.random.default_rng(0), 0.9
    )
    assert list(results) == ["far_surface"] and metrics["sim.near_surface.frames"] == 0
    assert np.isnan(metrics["sim.near_surface.base_rate"]) and "sim.near_surface.aligned.f1" not in metrics
    with pytest.raises(ValueError, match=r"near: expected one entry per scored frame \(24\), found 3"):
        surface_metrics(
            "sim", scores, episode, np.ones(3, dtype=bool), "", "aligned", 50, np.random.default_rng(0), 0.9
        )


def test_contact_rates_need_a_probability_head() -> None:
    scores, _, _ = _fixture()
    assert np.isnan(contact_rates(scores["no-prob"])).all()
    assert contact_rates(scores["aligned"]) == pytest.approx((0.125, 0.75))
