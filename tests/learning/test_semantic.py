"""learning.semantic: the part-segmentation net learns a plane rule, mIoU by hand, one-sided views."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learning.semantic import SegConfig, ToolClouds, iou_summary, part_iou, predict_parts, train_segmentation
from learning.semantic_data import XYZ, GivenFeatures, ScanAugment, augment_scan, flip_end_over_end, one_sided_view


def _sphere_clouds(n_clouds: int, n: int, rng: np.random.Generator) -> ToolClouds:
    """Points on spheres of 5 cm (normals radial); part 1 above the plane z = 0, part 0 below."""
    v = rng.normal(size=(n_clouds, n, 3))
    normals = v / np.linalg.norm(v, axis=-1, keepdims=True)
    points = 0.05 * normals
    return ToolClouds(
        points.astype(np.float32),
        normals.astype(np.float32),
        np.zeros(n_clouds, np.int64),
        (points[..., 2] > 0).astype(np.int64),
    )


def test_the_net_learns_a_two_part_plane_rule() -> None:
    rng = np.random.default_rng(0)
    clouds = _sphere_clouds(16, 128, rng)
    allowed = np.array([[True, True]])
    model, losses = train_segmentation(
        clouds,
        np.arange(12),
        allowed,
        XYZ(),
        SegConfig(steps=60, batch=4, lr=3e-3),
        ScanAugment(noise=0.0005, scale=0.05, rotation_deg=0.0, partial=0.5, flip=0.0),
        rng,
        seed=0,
    )
    assert losses[-1] < losses[0]
    test = ToolClouds(clouds.points[12:], clouds.normals[12:], clouds.category[12:], clouds.part[12:])
    prob = predict_parts(model, test, allowed, XYZ())
    iou = part_iou(prob.argmax(-1), test.part, test.category, allowed)
    assert np.nanmean(iou) > 0.9, iou


def test_masked_parts_get_zero_probability_and_rows_sum_to_one() -> None:
    rng = np.random.default_rng(1)
    clouds = _sphere_clouds(4, 160, rng)
    clouds = ToolClouds(clouds.points, clouds.normals, np.array([0, 1, 0, 1]), clouds.part)
    allowed = np.array([[True, True, False], [True, False, True]])
    labels = np.where(clouds.category[:, None] == 1, clouds.part * 2, clouds.part)  # category 1: parts 0 and 2
    clouds = ToolClouds(clouds.points, clouds.normals, clouds.category, labels)
    model, _ = train_segmentation(
        clouds, np.arange(4), allowed, XYZ(), SegConfig(steps=2, batch=2), ScanAugment(), rng, 0
    )
    prob = predict_parts(model, clouds, allowed, XYZ())
    assert np.all(prob[clouds.category == 0][..., 2] == 0) and np.all(prob[clouds.category == 1][..., 1] == 0)
    np.testing.assert_allclose(prob.sum(-1), 1.0, rtol=1e-5)
    # the same weights on a sparser scan (fewer points than SA1's centres): fewer centres, same masking
    sparse = ToolClouds(clouds.points[:, :40], clouds.normals[:, :40], clouds.category)
    assert predict_parts(model, sparse, allowed, XYZ()).shape == (4, 40, 3)


def test_part_iou_against_a_hand_computed_example() -> None:
    allowed = np.array([[True, True, False], [False, True, True]])
    true = np.array([[0, 0, 1, 1], [1, 1, 1, 1]])
    pred = np.array([[0, 1, 1, 1], [1, 1, 2, 2]])
    iou = part_iou(pred, true, np.array([0, 1]), allowed)
    # category 0: part 0 inter 1 / union 2; part 1 inter 2 / union 3; part 2 not its part
    # category 1: part 1 inter 2 / union 4; part 2 inter 0 / union 2
    want = np.array([[0.5, 2 / 3, np.nan], [np.nan, 0.5, 0.0]])
    np.testing.assert_allclose(iou, want)
    s = iou_summary(iou, ["a", "b"], ["p", "q", "r"], allowed)
    assert s["a"] == {"p": 0.5, "q": round(2 / 3, 6), "miou": round((0.5 + 2 / 3) / 2, 6)}
    assert s["b"] == {"q": 0.5, "r": 0.0, "miou": 0.25}
    assert s["miou"] == pytest.approx(((0.5 + 2 / 3) / 2 + 0.25) / 2, abs=1e-6)


def test_an_empty_union_is_nan_and_left_out_of_the_mean() -> None:
    allowed = np.array([[True, True]])
    iou = part_iou(np.zeros((1, 3), int), np.zeros((1, 3), int), np.array([0]), allowed)
    assert iou[0, 0] == 1.0 and math.isnan(iou[0, 1])
    assert iou_summary(iou, ["a"], ["p", "q"], allowed) == {"a": {"p": 1.0, "q": None, "miou": 1.0}, "miou": 1.0}


def test_one_sided_view_keeps_shapes_and_removes_the_far_side() -> None:
    rng = np.random.default_rng(2)
    clouds = _sphere_clouds(64, 200, rng)
    idx = one_sided_view(clouds.normals, 1.0, np.random.default_rng(3))
    assert idx.shape == (64, 200)
    # the same draw of the view direction as inside one_sided_view
    view = np.random.default_rng(3).normal(size=(64, 3))
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    seen = np.einsum("bnk,bk->bn", np.take_along_axis(clouds.normals, idx[..., None], axis=1), view)
    assert np.all(seen > 0)  # no point faces away from its view
    facing = (np.einsum("bnk,bk->bn", clouds.normals, view) > 0).sum(axis=1)
    distinct = np.array([len(np.unique(r)) for r in idx])
    np.testing.assert_array_equal(distinct, facing)  # every facing point kept, the rest repeats of them
    full = one_sided_view(clouds.normals, 0.0, rng)
    np.testing.assert_array_equal(full, np.broadcast_to(np.arange(200), (64, 200)))


def test_augment_scan_gathers_points_and_normals_by_its_index() -> None:
    rng = np.random.default_rng(4)
    clouds = _sphere_clouds(3, 50, rng)
    pts, nrm, idx = augment_scan(clouds.points, clouds.normals, ScanAugment(0.0, 0.0, 30.0, 1.0), rng)
    assert pts.shape == nrm.shape == (3, 50, 3)
    orig = np.take_along_axis(clouds.points, idx[..., None], axis=1)
    # a rotation about z: heights and distances to the axis kept
    np.testing.assert_allclose(pts[..., 2], orig[..., 2], atol=1e-7)
    np.testing.assert_allclose(np.hypot(pts[..., 0], pts[..., 1]), np.hypot(orig[..., 0], orig[..., 1]), atol=1e-7)


def test_given_features_must_match_the_cloud() -> None:
    src = GivenFeatures(channels=4)
    pts = np.zeros((2, 5, 3), np.float32)
    assert src.features(pts, pts, np.ones((2, 5, 4))).dtype == np.float32
    with pytest.raises(ValueError, match=r"expected shape \(2, 5, 4\), found \(2, 5, 3\)"):
        src.features(pts, pts, np.ones((2, 5, 3)))


def test_a_flip_turns_the_chosen_clouds_end_over_end_within_their_z_range() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform([-0.01, -0.005, 0.0], [0.01, 0.005, 0.1], size=(2, 64, 3))
    nrm = rng.normal(size=(2, 64, 3))
    which = np.array([True, False])
    p, n = flip_end_over_end(pts, nrm, which)
    np.testing.assert_array_equal(p[1], pts[1])
    np.testing.assert_allclose(p[0, :, 2], pts[0, :, 2].max() + pts[0, :, 2].min() - pts[0, :, 2])  # top <-> bottom
    np.testing.assert_allclose(p[0, :, :2], pts[0, :, :2] * [1, -1])  # a half turn about x, not a mirror
    np.testing.assert_allclose(n[0], nrm[0] * [1, -1, -1])
    again, _ = flip_end_over_end(p, n, which)
    np.testing.assert_allclose(again, pts)
