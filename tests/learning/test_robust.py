"""The robustness options of training: rest-relative tactile features and geometric domain randomisation."""

from __future__ import annotations

import numpy as np

from learning.clouds import Augment, GeometryAugment, perturb_geometry
from learning.samples import (
    FEATURE_SCALE,
    REST_FRAMES,
    compose_sample,
    frame_inputs,
    perturb_frames,
    tactile_features,
)
from learning.variants import VARIANTS

GEO = GeometryAugment(rotation_deg=0.5, translation=0.001, table=0.002, one_sided=1.0)


def _plane(z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[-0.5, -0.5, z], [0.5, -0.5, z], [0.5, 0.5, z], [-0.5, 0.5, z]])
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _sphere(rng: np.random.Generator, p: int = 256) -> tuple[np.ndarray, np.ndarray]:
    n = rng.normal(size=(p, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return 0.01 * n + np.array([0.0, 0.0, 0.02]), n


def _frames(seed: int = 0, count: int = 4, offset: np.ndarray | float = 0.0) -> list:
    rng = np.random.default_rng(seed)
    markers = rng.normal(0.0, 1e-4, size=(20, 2, 63, 3)) + offset
    hand = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0])
    out = []
    for i in range(count):
        pts, n = _sphere(rng)
        out.append(
            frame_inputs(
                pts,
                _plane(),
                0.01,
                hand,
                markers,
                3 * i + 2,
                prob=rng.random(256),
                force=rng.normal(size=(256, 3)),
                tool_normals=n,
            )
        )
    return out


def test_rest_relative_features_ignore_a_constant_offset_of_every_frame() -> None:
    depth = np.zeros(3)
    depth[2] = 1.5e-4  # a depth baseline (0.15 mm) on every marker of every frame
    field = np.random.default_rng(9).normal(0.0, 3e-4, size=(2, 63, 3))  # a preload field, any shape
    for offset in (depth, field):
        a, b = _frames(offset=0.0), _frames(offset=offset)
        for fa, fb in zip(a, b, strict=True):
            np.testing.assert_allclose(tactile_features(fa, "rest"), tactile_features(fb, "rest"), atol=1e-9)
            assert not np.allclose(tactile_features(fa, "absolute"), tactile_features(fb, "absolute"))


def test_rest_is_the_mean_of_the_first_frames_up_to_the_current_one() -> None:
    markers = np.random.default_rng(1).normal(size=(12, 2, 63, 3))
    hand = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0])
    pts = np.zeros((256, 3))
    late = frame_inputs(pts, _plane(), 0.01, hand, markers, 10)
    early = frame_inputs(pts, _plane(), 0.01, hand, markers, 1)  # causal: only frames 0 and 1 exist by then
    np.testing.assert_allclose(late.rest, markers[:REST_FRAMES].mean(0))
    np.testing.assert_allclose(early.rest, markers[:2].mean(0))
    np.testing.assert_allclose(tactile_features(late, "absolute"), late.history * FEATURE_SCALE)


def test_compose_sample_uses_the_reference_on_the_tactile_rows_only() -> None:
    variant = VARIANTS["sim-only"]
    (a,), (b,) = _frames(count=1), _frames(count=1, offset=2e-4)
    sa = compose_sample(a, variant, np.random.default_rng(3), Augment.none(), reference="rest")
    sb = compose_sample(b, variant, np.random.default_rng(3), Augment.none(), reference="rest")
    np.testing.assert_array_equal(sa.xyz, sb.xyz)
    np.testing.assert_allclose(sa.feats, sb.feats, atol=1e-5)
    absolute = compose_sample(a, variant, np.random.default_rng(3), Augment.none())
    np.testing.assert_array_equal(absolute.xyz, sa.xyz)
    tactile = absolute.feats[:, 0] == 2.0
    np.testing.assert_array_equal(absolute.feats[~tactile], sa.feats[~tactile])


def test_geometric_augmentation_keeps_labels_and_point_count_and_repeats_under_a_seed() -> None:
    frames = _frames(count=6)
    a = perturb_frames(frames, GEO, np.random.default_rng(4))
    b = perturb_frames(frames, GEO, np.random.default_rng(4))
    c = perturb_frames(frames, GEO, np.random.default_rng(5))
    for f, x, y, z in zip(frames, a, b, c, strict=True):
        assert x.tool_points.shape == f.tool_points.shape and x.prob.shape == f.prob.shape
        assert x.force.shape == f.force.shape
        np.testing.assert_array_equal(x.tool_points, y.tool_points)
        np.testing.assert_array_equal(x.env_vertices, y.env_vertices)
        np.testing.assert_array_equal(x.prob, y.prob)
        assert not np.array_equal(x.tool_points, z.tool_points)
        # every point keeps its own labels: the prob/force rows are the original rows of the kept points
        rows = np.array([int(np.flatnonzero(f.prob == v)[0]) for v in x.prob])
        np.testing.assert_array_equal(x.force, f.force[rows])
        np.testing.assert_array_equal(x.tool_normals, f.tool_normals[rows])
        # the tactile side and the environment's faces are not touched
        np.testing.assert_array_equal(x.history, f.history)
        np.testing.assert_array_equal(x.marker_positions, f.marker_positions)


def test_rigid_part_preserves_shape_labels_and_is_about_the_grasp_centre() -> None:
    frames = _frames(count=5)
    geo = GeometryAugment(rotation_deg=2.0, translation=0.0, table=0.003)
    out = perturb_frames(frames, geo, np.random.default_rng(0))
    for f, x in zip(frames, out, strict=True):
        np.testing.assert_array_equal(x.prob, f.prob)  # no one-sided view: the very same rows
        np.testing.assert_array_equal(x.force, f.force)
        d0 = np.linalg.norm(f.tool_points[:, None] - f.tool_points[None], axis=-1)
        d1 = np.linalg.norm(x.tool_points[:, None] - x.tool_points[None], axis=-1)
        np.testing.assert_allclose(d0, d1, atol=1e-12)
        centre = f.marker_positions.reshape(-1, 3).mean(0)
        np.testing.assert_allclose(
            np.linalg.norm(x.tool_points - centre, axis=1), np.linalg.norm(f.tool_points - centre, axis=1), atol=1e-12
        )
        shift = x.env_vertices - f.env_vertices
        np.testing.assert_allclose(shift[:, :2], 0.0)
        np.testing.assert_allclose(shift[:, 2], shift[0, 2])
        assert 0 < abs(shift[0, 2]) < 0.02


def test_one_sided_views_keep_only_points_facing_the_camera() -> None:
    rng = np.random.default_rng(2)
    pts, n = _sphere(rng)
    n[:2] = [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]  # the top faces every camera above the horizon, the bottom none
    pts[:2] = 0.01 * n[:2] + np.array([0.0, 0.0, 0.02])
    f = 8
    points, normals = np.broadcast_to(pts, (f, 256, 3)), np.broadcast_to(n, (f, 256, 3))
    centres = np.tile([0.0, 0.0, 0.05], (f, 1))
    pert = perturb_geometry(points, centres, normals, GeometryAugment(one_sided=1.0), np.random.default_rng(7))
    assert pert.points.shape == (f, 256, 3) and pert.rows.shape == (f, 256)
    for k in range(f):
        kept = np.unique(pert.rows[k])
        assert 0.25 * 256 <= len(kept) < 200  # about half the sphere faces the camera
        np.testing.assert_allclose(
            pert.points[k], pts[pert.rows[k]], atol=1e-12
        )  # no rigid part: the points themselves
        assert 0 in kept and 1 not in kept


def test_off_draws_nothing_and_returns_the_frames() -> None:
    frames = _frames(count=3)
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    assert not GeometryAugment().active
    out = perturb_frames(frames, GeometryAugment(), rng)
    assert all(x is f for x, f in zip(out, frames, strict=True))
    assert rng.bit_generator.state == state
