"""Contact-probability and force labels against closed forms and a naive reference (docs/design.md 5.4, 5.5)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from physics.environment import Environment
from physics.force_labels import clip_magnitudes, conserve_total, extrapolate_forces, frame_totals, label_forces
from physics.labels import (
    EnvironmentSDF,
    contact_probability,
    depth_modulation,
    place_points,
    prob_length_scale,
    quat_to_matrix,
)
from physics.socp import SocpInputs, SocpSolver, grasp_matrix
from physics.socp_problem import SocpConfig

K = 1.7
LAM = 0.005 / np.log(2.0) ** (1.0 / K)
TABLE_Z = 0.1
# Off the box's face diagonals and the world axes, so no query ray grazes an edge.
XY = (0.0131, -0.0217)


def closed_form_c(s: np.ndarray) -> np.ndarray:
    return np.exp(-((np.maximum(s, 0.0) / LAM) ** K))


def analytic_box_sdf(p: np.ndarray, center: np.ndarray, half: np.ndarray) -> np.ndarray:
    q = np.abs(p - center) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(q.max(axis=-1), 0.0)
    return outside + inside


@pytest.fixture(scope="module")
def table_sdf() -> EnvironmentSDF:
    return EnvironmentSDF.from_environment(Environment(table_z=TABLE_Z))


@pytest.fixture(scope="module")
def peeler_env() -> Environment:
    return Environment(
        table_z=TABLE_Z, cylinder_radius=0.02, cylinder_half_length=0.08, cylinder_x=0.05, cylinder_y=-0.03
    )


def points_above_table(heights: np.ndarray) -> np.ndarray:
    return np.stack([np.full_like(heights, XY[0]), np.full_like(heights, XY[1]), TABLE_Z + heights], axis=-1)


# --- contact probability -----------------------------------------------------------------------


def test_prob_length_scale_gives_half_at_5mm() -> None:
    lam = prob_length_scale()
    assert lam == pytest.approx(LAM, rel=1e-15)
    assert np.exp(-((0.005 / lam) ** K)) == pytest.approx(0.5, rel=1e-14)
    # The length scale follows the requested half-gap and sharpness.
    assert np.exp(-((0.002 / prob_length_scale(0.002, 2.0)) ** 2.0)) == pytest.approx(0.5, rel=1e-14)


def test_contact_probability_is_one_when_penetrating(table_sdf: EnvironmentSDF) -> None:
    """Paper erratum, penetrating end: inside the table (s < 0) c is exactly 1."""
    s = table_sdf.signed_distance(points_above_table(np.array([-0.001, -0.003, -0.02])))
    np.testing.assert_allclose(s, [-0.001, -0.003, -0.02], atol=1e-6)
    assert np.all(s < 0)
    np.testing.assert_array_equal(contact_probability(s), 1.0)


def test_contact_probability_half_at_5mm_gap_and_zero_far(table_sdf: EnvironmentSDF) -> None:
    """Paper erratum, far end: 0.5 at a 5 mm gap and ~0 at 5 cm (the literal paper formula gives 1)."""
    s = table_sdf.signed_distance(points_above_table(np.array([0.005, 0.05])))
    np.testing.assert_allclose(s, [0.005, 0.05], atol=1e-6)
    c = contact_probability(s)
    assert c[0] == pytest.approx(0.5, abs=1e-5)
    assert c[1] < 1e-12


def test_contact_probability_shape_matches_closed_form(table_sdf: EnvironmentSDF) -> None:
    heights = np.array([-0.001, 0.0, 0.0005, 0.001, 0.0025, 0.004, 0.005, 0.0075, 0.01, 0.015, 0.02])
    s = table_sdf.signed_distance(points_above_table(heights))
    # Open3D works in float32: the distance to a plane at z = 0.1 is good to ~1e-7 m.
    np.testing.assert_allclose(s, heights, atol=1e-6)
    c = contact_probability(s)
    np.testing.assert_allclose(c, closed_form_c(s), rtol=1e-14, atol=0)  # exactly the formula
    np.testing.assert_allclose(c, closed_form_c(heights), atol=1e-5)  # and at the true heights
    assert np.all(np.diff(c) <= 0)  # monotone falloff with the gap
    assert c[heights <= 0].min() == 1.0


# --- depth modulation --------------------------------------------------------------------------


def test_depth_modulation_values() -> None:
    # Arguments are signed distances s; the paper's d is -s.
    s = np.array([0.0, 0.005, 0.01, 0.1, -0.005, 0.0025, -0.01])
    expected = np.array([1.0, 0.0, 0.0, 0.0, np.sqrt(2.0), np.sqrt(0.5), np.sqrt(3.0)])
    np.testing.assert_allclose(depth_modulation(s), expected, rtol=1e-15, atol=1e-15)
    with pytest.raises(ValueError):
        depth_modulation(s, d_thresh=0.005)


# --- Open3D signed distance --------------------------------------------------------------------


def test_signed_distance_matches_analytic_box(table_sdf: EnvironmentSDF) -> None:
    env = Environment(table_z=TABLE_Z)
    half = np.array([env.table_half_x, env.table_half_y, env.table_half_z])
    rng = np.random.default_rng(0)
    p = rng.uniform([-0.6, -0.6, -0.05], [0.6, 0.6, 0.25], size=(4000, 3))
    expected = analytic_box_sdf(p, env.table_center, half)
    assert (expected < 0).sum() > 200 and (expected > 0).sum() > 200  # both sides sampled
    s = table_sdf.signed_distance(p)
    assert s.dtype == np.float64 and s.shape == (4000,)
    np.testing.assert_allclose(s, expected, atol=1e-5)


def test_signed_distance_keeps_leading_shape_and_pickles(table_sdf: EnvironmentSDF) -> None:
    p = points_above_table(np.linspace(0.001, 0.006, 6)).reshape(2, 3, 3)
    s = table_sdf.signed_distance(p)
    assert s.shape == (2, 3)
    assert table_sdf.signed_distance(p[0, 0]).shape == ()
    assert table_sdf.signed_distance(np.zeros((0, 3))).shape == (0,)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(table_sdf)).signed_distance(p), s)


def test_signed_distance_rejects_open_mesh() -> None:
    import trimesh

    box = trimesh.creation.box()
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-1], process=False)
    with pytest.raises(ValueError, match="watertight"):
        EnvironmentSDF(open_box)


def test_signed_distance_on_peeler_cylinder(peeler_env: Environment) -> None:
    sdf = EnvironmentSDF.from_environment(peeler_env)
    top = peeler_env.cylinder_center + np.array([0.011, 0.0, peeler_env.cylinder_radius])
    p = np.stack([top, top + [0.0, 0.0, 0.01]])
    s = sdf.signed_distance(p)
    assert s[0] == pytest.approx(0.0, abs=1e-6)
    assert s[1] == pytest.approx(0.01, abs=1e-6)
    # Inside the cylinder is inside the environment; beside it the table top still counts.
    inside = peeler_env.cylinder_center + np.array([0.0, 0.0, 0.005])
    beside = np.array([peeler_env.cylinder_x, peeler_env.cylinder_y + 0.1, TABLE_Z + 0.003])
    s2 = sdf.signed_distance(np.stack([inside, beside]))
    assert s2[0] < -0.01
    assert s2[1] == pytest.approx(0.003, abs=1e-6)


# --- poses -------------------------------------------------------------------------------------


def test_place_points_matches_scipy() -> None:
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(17, 3)) * 0.05
    rot = Rotation.random(5, random_state=2)
    q = rot.as_quat()  # xyzw
    q[1] *= 1.3  # unnormalized input is normalized
    poses = np.concatenate([rng.normal(size=(5, 3)), q], axis=1)
    world = place_points(pts, poses)
    assert world.shape == (5, 17, 3)
    for f in range(5):
        np.testing.assert_allclose(world[f], rot[f].apply(pts) + poses[f, :3], atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(np.array([0.0, 0.0, 0.0, 1.0])), np.eye(3), atol=0)


# --- force extrapolation -----------------------------------------------------------------------


def test_one_contact_gives_depth_modulated_contact_force() -> None:
    """With one contact Σw cancels: f_i = S(d_i) F n, whatever the distance."""
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.02, 0.02, size=(1, 50, 3))
    sdf = rng.uniform(-0.006, 0.008, size=(1, 50))
    n = np.array([0.2, -0.1, 1.0]) / np.linalg.norm([0.2, -0.1, 1.0])
    force = 7.5 * n
    f = extrapolate_forces(pts, sdf, np.array([[0.001, 0.0, 0.0]]), force[None], np.array([0, 1]))
    mag = np.linalg.norm(f[0], axis=-1)
    s_mod = depth_modulation(sdf[0])
    np.testing.assert_allclose(mag, s_mod * 7.5, rtol=1e-12, atol=1e-15)
    on = s_mod > 0
    assert on.sum() > 10 and (~on).sum() > 3
    np.testing.assert_allclose(f[0][on] / mag[on, None], np.broadcast_to(n, (on.sum(), 3)), atol=1e-12)
    np.testing.assert_array_equal(f[0][~on], 0.0)


def test_two_contacts_weighted_average_by_hand() -> None:
    # p = origin; x1 at 1 cm: w1 = 1/(1 + 0.5²) = 0.8; x2 at 2 cm: w2 = 1/(1 + 1²) = 0.5.
    pts = np.zeros((1, 1, 3))
    sdf = np.array([[-0.005]])  # 5 mm penetration: S = sqrt(2)
    xs = np.array([[0.01, 0.0, 0.0], [0.0, 0.02, 0.0]])
    fs = np.array([[0.0, 0.0, 10.0], [3.0, 0.0, 0.0]])
    f = extrapolate_forces(pts, sdf, xs, fs, np.array([0, 2]))
    expected = np.sqrt(2.0) * (0.8 * fs[0] + 0.5 * fs[1]) / 1.3
    np.testing.assert_allclose(f[0, 0], expected, rtol=1e-14)
    # Locality: next to contact 1 the label is nearly contact 1's force (w1 = 1, w2 = 1/(1 + 2500·5e-4)).
    near1 = np.array([[[0.01, 0.0, 0.0]]])
    f1 = extrapolate_forces(near1, np.zeros((1, 1)), xs, fs, np.array([0, 2]))[0, 0]
    w2 = 1.0 / (1.0 + 2500 * (0.01**2 + 0.02**2))
    np.testing.assert_allclose(f1, (fs[0] + w2 * fs[1]) / (1 + w2), rtol=1e-14)
    assert np.linalg.norm(f1 - fs[0]) < np.linalg.norm(f1 - fs[1])


def test_frames_without_contacts_are_zero() -> None:
    rng = np.random.default_rng(4)
    n_frames, n_pts = 6, 30
    pts = rng.uniform(-0.02, 0.02, size=(n_frames, n_pts, 3))
    sdf = np.full((n_frames, n_pts), -0.001)  # every point penetrating: S > 0 everywhere
    counts = np.array([0, 2, 0, 0, 3, 0])  # empty first, last and in-between frames
    offsets = np.concatenate([[0], np.cumsum(counts)])
    xs = rng.uniform(-0.02, 0.02, size=(5, 3))
    fs = rng.normal(size=(5, 3))
    f = extrapolate_forces(pts, sdf, xs, fs, offsets)
    for frame in np.flatnonzero(counts == 0):
        np.testing.assert_array_equal(f[frame], 0.0)
    for frame in np.flatnonzero(counts > 0):
        assert np.all(np.linalg.norm(f[frame], axis=-1) > 0)
        a, b = offsets[frame], offsets[frame + 1]
        one = slice(frame, frame + 1)
        alone = extrapolate_forces(pts[one], sdf[one], xs[a:b], fs[a:b], np.array([0, b - a]))
        np.testing.assert_allclose(f[frame], alone[0], rtol=1e-14)
    # All frames empty.
    no_contacts = np.zeros(n_frames + 1, dtype=np.int64)
    z = extrapolate_forces(pts, sdf, np.zeros((0, 3)), np.zeros((0, 3)), no_contacts)
    np.testing.assert_array_equal(z, 0.0)
    with pytest.raises(ValueError):
        extrapolate_forces(pts, sdf, xs, fs, offsets[:-1])


def naive_extrapolate(pts, sdf, xs, fs, offsets, lam=50.0, d_thresh=-0.005):
    out = np.zeros_like(pts)
    for f in range(pts.shape[0]):
        for i in range(pts.shape[1]):
            num = np.zeros(3)
            den = 0.0
            for j in range(offsets[f], offsets[f + 1]):
                w = 1.0 / (1.0 + (lam * np.linalg.norm(xs[j] - pts[f, i])) ** 2)
                num += w * fs[j]
                den += w
            if den > 0:
                d = -sdf[f, i]
                s_mod = np.sqrt(max(1.0 - d / d_thresh, 0.0))
                out[f, i] = s_mod * num / den
    return out


@pytest.mark.parametrize("max_pairs", [750_000, 60, 1])
def test_extrapolate_matches_naive_reference(max_pairs: int) -> None:
    rng = np.random.default_rng(5)
    n_frames, n_pts = 14, 25
    counts = rng.integers(0, 6, size=n_frames)
    counts[0] = counts[-1] = 0
    counts[5] = 5
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    pts = rng.uniform(-0.03, 0.03, size=(n_frames, n_pts, 3))
    sdf = rng.uniform(-0.008, 0.008, size=(n_frames, n_pts))
    xs = rng.uniform(-0.03, 0.03, size=(offsets[-1], 3))
    fs = rng.normal(scale=5.0, size=(offsets[-1], 3))
    got = extrapolate_forces(pts, sdf, xs, fs, offsets, max_pairs=max_pairs)
    np.testing.assert_allclose(got, naive_extrapolate(pts, sdf, xs, fs, offsets), rtol=1e-12, atol=1e-14)


# --- clipping ----------------------------------------------------------------------------------


def random_dirs(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_clipping_caps_exactly_top_two_percent() -> None:
    rng = np.random.default_rng(6)
    n_pts = 1200
    forces = np.zeros((3, n_pts, 3))
    mags = rng.permutation(np.arange(1.0, 1002.0))  # 1001 nonzero magnitudes 1..1001
    idx = rng.choice(n_pts, size=1001, replace=False)
    dirs = random_dirs(rng, 1001)
    forces[0, idx] = mags[:, None] * dirs
    forces[1, 7] = [0.0, 0.0, 1e6]  # a lone nonzero point: nothing to compare it with
    out = clip_magnitudes(forces)
    cap = np.percentile(mags, 98.0)
    assert cap == 981.0  # (1001 - 1)·0.98 = 980 → the 981st value
    changed = np.any(out[0] != forces[0], axis=-1)
    assert changed.sum() == 20
    new_mag = np.linalg.norm(out[0], axis=-1)
    np.testing.assert_allclose(new_mag[changed], cap, rtol=1e-14)
    assert np.all(np.linalg.norm(forces[0][changed], axis=-1) > cap)
    old = forces[0][changed]
    np.testing.assert_allclose(
        out[0][changed] / new_mag[changed, None], old / np.linalg.norm(old, axis=-1, keepdims=True), atol=1e-14
    )
    np.testing.assert_array_equal(out[1], forces[1])
    np.testing.assert_array_equal(out[2], 0.0)


def test_clipping_uses_nonzero_points_only() -> None:
    """A small contact patch survives clipping: a percentile over all 256 points would be 0."""
    rng = np.random.default_rng(7)
    forces = np.zeros((1, 256, 3))
    patch = np.array([3, 40, 41, 90, 200])
    mags = np.array([1.0, 2.0, 3.0, 4.0, 10.0])
    forces[0, patch] = mags[:, None] * random_dirs(rng, 5)
    out = clip_magnitudes(forces)
    new_mag = np.linalg.norm(out[0, patch], axis=-1)
    cap = np.percentile(mags, 98.0)  # 4 + 0.92·6 = 9.52
    np.testing.assert_allclose(new_mag, np.minimum(mags, cap), rtol=1e-14)
    assert np.all(new_mag > 0)


def test_clipping_matches_per_frame_percentile() -> None:
    rng = np.random.default_rng(8)
    n_frames, n_pts = 40, 64
    forces = rng.normal(size=(n_frames, n_pts, 3)) * rng.lognormal(size=(n_frames, n_pts, 1))
    keep = rng.random((n_frames, n_pts)) < rng.random((n_frames, 1))
    forces *= keep[:, :, None]
    out = clip_magnitudes(forces, percentile=90.0)
    for f in range(n_frames):
        mag = np.linalg.norm(forces[f], axis=-1)
        nz = mag > 0
        if nz.sum() < 2:
            np.testing.assert_array_equal(out[f], forces[f])
            continue
        cap = np.percentile(mag[nz], 90.0)
        scale = np.where(mag > cap, cap / np.where(nz, mag, 1.0), 1.0)
        np.testing.assert_allclose(out[f], forces[f] * scale[:, None], rtol=1e-13, atol=0)


def random_labelling_frames(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Four frames (one empty), 60 points, 7 contacts with tilted normals: points, sdf, xs, F_j n_j, offsets."""
    counts = np.array([1, 0, 4, 2])
    offsets = np.concatenate([[0], np.cumsum(counts)])
    pts = rng.uniform(-0.02, 0.02, size=(4, 60, 3))
    sdf = rng.uniform(-0.004, 0.006, size=(4, 60))
    xs = rng.uniform(-0.02, 0.02, size=(7, 3))
    normals = random_dirs(rng, 7) * 0.3 + [0.0, 0.0, 1.0]
    fs = rng.uniform(0.5, 3.0, size=(7, 1)) * normals / np.linalg.norm(normals, axis=-1, keepdims=True)
    return pts, sdf, xs, fs, offsets


def test_label_forces_is_extrapolate_clip_then_conserve() -> None:
    pts, sdf, xs, fs, offsets = random_labelling_frames(np.random.default_rng(9))
    expected = conserve_total(clip_magnitudes(extrapolate_forces(pts, sdf, xs, fs, offsets)), fs, offsets)
    np.testing.assert_array_equal(label_forces(pts, sdf, xs, fs, offsets), expected)


# --- one force-label convention: labels add up to the manifold's net normal force (paper erratum 4) ---


def test_frame_totals_are_norms_of_vector_sums() -> None:
    # Two contacts at right angles, 3 N and 4 N: the net force is 5 N, not the 7 N of the magnitudes.
    fs = np.array([[3.0, 0.0, 0.0], [0.0, 0.0, 4.0], [0.0, 1.0, 0.0]])
    forces = np.zeros((3, 2, 3))
    forces[0] = [[1.0, 2.0, 0.0], [1.0, 0.0, 2.0]]  # Σ = (2, 2, 2)
    manifold, label = frame_totals(forces, fs, np.array([0, 2, 2, 3]))
    np.testing.assert_allclose(manifold, [5.0, 0.0, 1.0], rtol=1e-15)
    np.testing.assert_allclose(label, [np.sqrt(12.0), 0.0, 0.0], rtol=1e-15)


def test_one_contact_spreads_its_force_in_proportion_to_the_depth_modulation() -> None:
    """One 2 N contact: the paper gives f_i = S(d_i) F n (sum 2·ΣS); conserved, f_i = F n S_i / Σ_k S_k."""
    pts = points_above_table(np.array([0.0, 0.0, 0.0, 0.0025, 0.006]))[None]
    sdf = np.array([[0.0, 0.0, 0.0, 0.0025, 0.006]])  # S = 1, 1, 1, sqrt(1/2), 0
    n = np.array([0.0, 0.6, 0.8])
    f = label_forces(pts, sdf, pts[0, :1], 2.0 * n[None], np.array([0, 1]))[0]
    s_mod = np.array([1.0, 1.0, 1.0, np.sqrt(0.5), 0.0])
    np.testing.assert_allclose(f, 2.0 * (s_mod / s_mod.sum())[:, None] * n, rtol=1e-14, atol=0)
    np.testing.assert_allclose(f.sum(0), 2.0 * n, rtol=1e-14)  # one direction: the vector sum itself matches
    seed = extrapolate_forces(pts, sdf, pts[0, :1], 2.0 * n[None], np.array([0, 1]))[0]
    assert np.linalg.norm(seed.sum(0)) / 2.0 == pytest.approx(3.0 + np.sqrt(0.5), rel=1e-14)  # what it fixes


def test_labels_carry_the_manifold_total_with_the_seed_profile() -> None:
    pts, sdf, xs, fs, offsets = random_labelling_frames(np.random.default_rng(10))
    got = label_forces(pts, sdf, xs, fs, offsets)
    seed = clip_magnitudes(extrapolate_forces(pts, sdf, xs, fs, offsets))
    manifold, label = frame_totals(got, fs, offsets)
    by_hand = [np.linalg.norm(fs[a:b].sum(0)) for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
    np.testing.assert_allclose(manifold, by_hand, rtol=1e-14)
    assert manifold[1] == 0.0 and np.all(manifold[[0, 2, 3]] > 0.5)
    np.testing.assert_allclose(label, manifold, rtol=1e-12)
    seed_total = frame_totals(seed, fs, offsets)[1]
    assert np.all(seed_total[[0, 2, 3]] > 2.0 * manifold[[0, 2, 3]])  # the paper's sum is several times too big
    np.testing.assert_array_equal(got[1], 0.0)  # no contact: no force
    for f in (0, 2, 3):
        on = np.linalg.norm(seed[f], axis=-1) > 0
        assert 5 < on.sum() < 60
        np.testing.assert_array_equal(got[f][~on], 0.0)
        # one positive scalar per frame: every component of every point scaled alike
        scale = manifold[f] / seed_total[f]
        np.testing.assert_allclose(got[f], scale * seed[f], rtol=1e-13, atol=0)


def test_a_frame_with_contacts_but_no_point_in_the_gap_stays_zero() -> None:
    pts = points_above_table(np.array([0.01, 0.02]))[None]
    sdf = np.array([[0.01, 0.02]])  # both beyond the 5 mm gap: S = 0
    f = label_forces(pts, sdf, pts[0, :1], np.array([[0.0, 0.0, 1.5]]), np.array([0, 1]))
    np.testing.assert_array_equal(f, 0.0)
    manifold, label = frame_totals(f, np.array([[0.0, 0.0, 1.5]]), np.array([0, 1]))
    assert manifold[0] == 1.5 and label[0] == 0.0  # visible on the artifact's totals


def test_conserve_total_is_deterministic_and_scale_free() -> None:
    pts, sdf, xs, fs, offsets = random_labelling_frames(np.random.default_rng(11))
    seed = clip_magnitudes(extrapolate_forces(pts, sdf, xs, fs, offsets))
    a = conserve_total(seed, fs, offsets)
    np.testing.assert_array_equal(a, conserve_total(seed.copy(), fs, offsets))
    np.testing.assert_allclose(conserve_total(7.0 * seed, fs, offsets), a, rtol=1e-14)  # the paper's scale drops out
    np.testing.assert_allclose(conserve_total(seed, 3.0 * fs, offsets), 3.0 * a, rtol=1e-14)  # the manifold's stays


def test_sim_labels_and_socp_pseudo_labels_share_the_total() -> None:
    """The same contacts labelled both ways: the sim labels (extrapolated, conserved) and the SOCP's
    explanation of the wrench those contacts put on the gripper add up to the same net force."""
    gx, gy = np.meshgrid(np.linspace(-0.01, 0.01, 5), np.linspace(-0.004, 0.004, 3))
    bottom = np.stack([gx.ravel(), gy.ravel(), np.zeros(15)], axis=-1)  # a flat face on the table (z = 0)
    above = bottom[:6] + [0.0, 0.0, 0.02]
    pts = np.concatenate([bottom, above])[None]
    sdf = pts[..., 2]
    xs, fs = bottom[[0, 9]], np.array([[0.0, 0.0, 1.5], [0.0, 0.0, 0.5]])  # manifold: 2 N up
    offsets = np.array([0, 2])
    sim = label_forces(pts, sdf, xs, fs, offsets)
    pose = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0])
    w_tac = (grasp_matrix(xs, pose) @ fs.ravel())[None]
    up = np.broadcast_to([0.0, 0.0, 1.0], pts.shape)
    real = SocpSolver(SocpConfig()).solve_frames(SocpInputs(pts, up, contact_probability(sdf), pose[None], w_tac))
    assert real.valid[0]
    for labels, rtol in ((sim, 1e-12), (real.forces, 1e-4)):
        manifold, label = frame_totals(labels, fs, offsets)
        assert manifold[0] == pytest.approx(2.0, rel=1e-15)
        assert label[0] == pytest.approx(manifold[0], rel=rtol)


def test_episode_forces_labels_only_contact_frames_with_the_same_bits() -> None:
    """episode_forces labels only the frames with contacts and may take the stored SDF; both give, bit for bit,
    label_forces + frame_totals over the whole episode (what label_force.zarr held before label-force read the
    stored SDF, docs/decisions.md #13)."""
    from physics.force_labels import EpisodeContacts, episode_forces
    from physics.labels import EpisodeGeometry, episode_sdf

    rng = np.random.default_rng(11)
    n_frames, n_pts = 9, 40
    pts_tool = rng.uniform(-0.01, 0.01, size=(n_pts, 3))
    poses = np.zeros((n_frames, 7))
    poses[:, :2] = XY
    poses[:, 2] = TABLE_Z + np.linspace(0.02, -0.002, n_frames)  # descends through the table top
    poses[:, 3:] = Rotation.from_rotvec(rng.normal(scale=0.3, size=(n_frames, 3))).as_quat()
    geo = EpisodeGeometry(pts_tool, poses, Environment(table_z=TABLE_Z).to_vector())
    counts = np.array([0, 0, 2, 0, 3, 1, 0, 4, 0])
    offsets = np.concatenate([[0], np.cumsum(counts)])
    c = int(offsets[-1])
    contacts = EpisodeContacts(
        offsets=offsets,
        pos_world=rng.uniform(-0.01, 0.01, size=(c, 3)) + poses[0, :3],
        normal=np.tile([0.0, 0.0, 1.0], (c, 1)),
        normal_force=rng.uniform(0.1, 2.0, size=c),
    )
    sdf = episode_sdf(geo)
    cforce = contacts.normal * contacts.normal_force[:, None]
    want = label_forces(place_points(pts_tool, poses), sdf, contacts.pos_world, cforce, offsets)
    want_totals = frame_totals(want, cforce, offsets)
    for got in (episode_forces(geo, contacts), episode_forces(geo, contacts, sdf=sdf.astype(np.float32))):
        assert got[0].tobytes() == want.tobytes()
        assert got[1].tobytes() == want_totals[0].tobytes() and got[2].tobytes() == want_totals[1].tobytes()
    assert np.any(want != 0) and np.all(want[counts == 0] == 0)
    with pytest.raises(ValueError, match="sdf must have shape"):
        episode_forces(geo, contacts, sdf=sdf[1:])
