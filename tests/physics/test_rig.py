"""The rig errors of a synthetic world (physics/rig.py): each against its geometric or algebraic definition."""

from __future__ import annotations

import numpy as np
import pytest

from physics.pads import MARKERS, PADS, marker_grid
from physics.rig import PoseError, RigSensor, ScanModel, apply_rig_sensor, recorded_tool_pose, scan_tool
from physics.rotations import matrix_to_rotvec, quat_to_matrix, rotvec_to_matrix
from physics.tools import CATEGORIES, ToolRequest, generate_tool, part_of_points
from schemas.params.tools import ToolsParams


def _tool(category: str = "scraper", seed: int = 0):
    tp = ToolsParams()
    return generate_tool(
        ToolRequest(
            category,
            getattr(tp, category).model_dump(),
            getattr(tp.density, category),
            tp.grasp_fraction,
            256,
            4000,
            np.random.default_rng(seed),
        )
    )


def _episode(n: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A hand that moves and turns, and a tool that sits 5 cm below it, turned a little in the hand."""
    t = np.linspace(0.0, 2.0, n)
    rv = np.stack([0.3 * t, 0.1 * np.ones(n), -0.2 * t], axis=1)
    hand_r = rotvec_to_matrix(rv)
    hand = np.concatenate([np.stack([0.1 * t, 0.02 * t, 0.3 - 0.01 * t], 1), _quat(hand_r)], axis=1)
    in_hand_r = rotvec_to_matrix(np.array([0.05, -0.02, 0.01]))
    in_hand_p = np.array([0.001, 0.0, -0.05])
    tool_p = hand[:, :3] + hand_r @ in_hand_p
    tool = np.concatenate([tool_p, _quat(hand_r @ in_hand_r)], axis=1)
    return t, hand, tool


def _quat(r: np.ndarray) -> np.ndarray:
    from physics.rotations import matrix_to_quat

    return matrix_to_quat(r)


def _world_point(pose: np.ndarray, p_tool: np.ndarray) -> np.ndarray:
    return pose[:, :3] + quat_to_matrix(pose[:, 3:]) @ p_tool


def test_no_pose_error_records_the_true_pose() -> None:
    t, hand, tool = _episode()
    np.testing.assert_array_equal(recorded_tool_pose(t, hand, tool, PoseError(), np.random.default_rng(0)), tool)


def test_rotation_error_turns_about_the_grasp_centre() -> None:
    """With rotation only, the tool point at the hand's origin stays put; a point 5 cm off moves by ~ angle x 5 cm."""
    t, hand, tool = _episode()
    rec = recorded_tool_pose(t, hand, tool, PoseError(rotation=0.03), np.random.default_rng(1))
    r_tool = quat_to_matrix(tool[:, 3:])
    centre = np.einsum("tji,tj->ti", r_tool, hand[:, :3] - tool[:, :3])  # hand origin in the tool frame
    for k in (0, len(t) - 1):
        np.testing.assert_allclose(_world_point(rec[k : k + 1], centre[k]), hand[k : k + 1, :3], atol=1e-12)
    # the relative rotation true -> recorded is the same constant angle at every frame
    rel = np.einsum("tji,tjk->tik", r_tool, quat_to_matrix(rec[:, 3:]))
    angles = np.linalg.norm(matrix_to_rotvec(rel), axis=1)
    np.testing.assert_allclose(angles, angles[0], rtol=1e-9)
    assert 0.005 < angles[0] < 0.2


def test_slip_grows_linearly_with_time() -> None:
    t, hand, tool = _episode()
    rec = recorded_tool_pose(t, hand, tool, PoseError(slip_rotation=0.02), np.random.default_rng(2))
    rel = np.einsum("tji,tjk->tik", quat_to_matrix(tool[:, 3:]), quat_to_matrix(rec[:, 3:]))
    angles = np.linalg.norm(matrix_to_rotvec(rel), axis=1)
    assert angles[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(angles, angles[-1] * (t - t[0]) / (t[-1] - t[0]), rtol=1e-6, atol=1e-12)


def test_translation_error_moves_every_point_by_the_same_offset() -> None:
    t, hand, tool = _episode()
    rec = recorded_tool_pose(t, hand, tool, PoseError(translation=2e-3), np.random.default_rng(3))
    offs = [np.linalg.norm(_world_point(rec, p) - _world_point(tool, p), axis=1) for p in np.eye(3) * 0.05]
    for o in offs:
        np.testing.assert_allclose(o, offs[0], rtol=1e-9)
    assert 1e-4 < offs[0][0] < 1e-2


def _surface_distance(tool, points: np.ndarray) -> np.ndarray:
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(tool.vertices.astype(np.float32)), o3d.core.Tensor(tool.faces.astype(np.uint32))
    )
    return scene.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()


@pytest.mark.parametrize("category", CATEGORIES)
def test_one_sided_occluded_scan(category: str) -> None:
    tool = _tool(category)
    scan = scan_tool(tool, ScanModel(one_sided=True, finger_radius=0.012, dense=8000), np.random.default_rng(4))
    assert scan.points.shape == tool.points.shape and scan.view is not None
    # every point lies on the tool's surface, faces the camera, and is outside the fingers
    assert _surface_distance(tool, scan.points).max() < 3e-5  # float32 distance: ~sqrt(eps) x size
    assert (scan.normals @ scan.view > 0).all()
    rel = scan.points - tool.grasp_pose[:3]
    assert (np.hypot(rel[:, 0], rel[:, 2]) > 0.012).all()
    np.testing.assert_array_equal(scan.part, part_of_points(scan.points, tool.hulls))
    # and the full view does reach the far side: the scan is one-sided for real
    assert (tool.normals @ scan.view < -0.5).any()


def test_scan_off_is_the_generator_cloud() -> None:
    tool = _tool()
    scan = scan_tool(tool, ScanModel(), np.random.default_rng(0))
    assert scan.points is tool.points and scan.part is tool.part


def test_rig_sensor_gains_shading_and_depth_baseline() -> None:
    rng = np.random.default_rng(5)
    field = rng.normal(0.0, 1e-4, size=(6, PADS, MARKERS, 3))
    out = apply_rig_sensor(field, RigSensor(pad_gain=(1.0, 0.5), shading=0.4, depth_offset=1e-4), rng)
    r2 = np.sum(marker_grid() ** 2, axis=1)
    centre, corner = int(np.argmin(r2)), int(np.argmax(r2))
    np.testing.assert_allclose(out[:, 0, centre, :2], field[:, 0, centre, :2])
    np.testing.assert_allclose(out[:, 1, centre, :2], 0.5 * field[:, 1, centre, :2])
    np.testing.assert_allclose(out[:, 0, corner, :2], 0.6 * field[:, 0, corner, :2])
    np.testing.assert_allclose(out[:, 1, corner, 2], 0.3 * field[:, 1, corner, 2] + 1e-4)


def test_outliers_hit_the_configured_share_of_markers() -> None:
    rng = np.random.default_rng(6)
    field = np.zeros((400, PADS, MARKERS, 3))
    out = apply_rig_sensor(field, RigSensor(outlier_rate=0.02, outlier_size=3e-4), rng)
    hit = np.abs(out).sum(-1) > 0
    n = hit.size
    assert abs(hit.mean() - 0.02) < 4 * np.sqrt(0.02 * 0.98 / n)
    assert np.std(out[hit]) == pytest.approx(3e-4, rel=0.05)


def test_inactive_rig_sensor_is_the_identity() -> None:
    field = np.ones((2, PADS, MARKERS, 3))
    assert apply_rig_sensor(field, RigSensor(), np.random.default_rng(0)) is field
