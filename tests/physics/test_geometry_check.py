"""The geometry check of diagnose: contact gaps of the recorded tool above the recorded table, one-sided scans."""

from __future__ import annotations

import numpy as np
import pytest

from physics.diagnose.geometry import GAP_TOLERANCE, compare_geometry, contact_gaps, one_sidedness, robust_spread
from physics.rotations import matrix_to_quat, rotvec_to_matrix


def _sphere(n: int, rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_contact_gap_is_the_lowest_recorded_point_above_the_table_in_contact_frames() -> None:
    rng = np.random.default_rng(0)
    points = 0.01 * _sphere(400, rng)[None]  # one tool: a 1 cm sphere about its origin
    frames = 6
    rot = rotvec_to_matrix(rng.normal(0, 0.5, (frames, 3)))  # any orientation: a sphere's lowest point is -r
    pose = np.concatenate([np.tile([0.1, 0.2, 0.0], (frames, 1)), matrix_to_quat(rot)], axis=1)
    pose[:, 2] = [0.05, 0.05, 0.012, 0.012, 0.05, 0.013]  # centre heights; contact in frames 2, 3 and 5
    phase = np.array([0, 0, 1, 1, 2, 1], dtype=np.int8)
    table = np.zeros(frames)
    gaps = contact_gaps(points, np.zeros(frames, dtype=int), pose, table, phase, np.array([0, 4, 6]))
    np.testing.assert_allclose(gaps, [0.002, 0.003], atol=2e-4)  # centre - r - table, the sampled sphere's min
    assert (
        contact_gaps(
            points, np.zeros(frames, dtype=int), pose, table, np.zeros(frames, dtype=np.int8), np.array([0, 6])
        ).size
        == 0
    )  # no contact frames: no gap


def test_a_whole_scan_s_normals_cancel_and_a_one_sided_one_s_do_not() -> None:
    rng = np.random.default_rng(1)
    whole = _sphere(2000, rng)
    half = whole[whole[:, 2] > 0]
    r = one_sidedness(np.stack([whole[:900], half[:900]]))
    assert r[0] < 0.05 and r[1] == pytest.approx(0.5, abs=0.05)  # a hemisphere's mean normal: 1/2


def test_geometry_remedies_are_the_measured_excess_over_the_simulator() -> None:
    rng = np.random.default_rng(2)
    sim_gaps = rng.normal(3e-4, 3e-4, 200)
    measured = rng.normal(1.5e-3, 3e-3, 400)
    measured[:20] = 0.05  # episodes whose contact is not with the table: outside the robust spread
    whole = np.stack([_sphere(500, rng) for _ in range(4)])
    half = np.stack([s[s[:, 2] > 0][:200] for s in (_sphere(1000, rng) for _ in range(2))])
    out = compare_geometry(sim_gaps, measured, whole, np.concatenate([whole[:2, :200], half]))
    assert out["contact_gap"]["excess_spread"] == pytest.approx(np.sqrt(3e-3**2 - 3e-4**2), rel=0.15)
    assert out["scan"]["one_sided_share"] == 0.5
    assert out["remedy"] == {
        "train.geometry.table": pytest.approx(out["contact_gap"]["excess_spread"], abs=1e-6),
        "train.geometry.one_sided": 0.5,
    }
    same = compare_geometry(sim_gaps, rng.normal(3e-4, 3e-4, 100), whole, whole)
    assert same["remedy"] == {} and same["contact_gap"]["excess_spread"] < GAP_TOLERANCE
    assert robust_spread(np.array([])) == 0.0
