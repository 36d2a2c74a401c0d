"""Procedural tools (docs/design.md 5.1): contract and geometry of physics.tools.

Every expected number here is derived by hand from the builders' construction (the part boxes,
prisms and 32-gons in physics/tools.py), not read back from the generator.

Precision note: the union mesh comes out of trimesh's manifold engine, which hands the vertices to
manifold3d as float32 (trimesh.boolean.boolean_manifold), so every mesh coordinate is a float64
holding a float32 value. Exact mesh measurements are therefore compared within one float32 ulp of
the expected coordinate (<= 1.5e-8 m at these sizes); see test_mesh_is_float64_exact (xfail).
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from physics import tools as tools_mod
from physics.labels import EnvironmentSDF
from physics.tools import (
    CATEGORIES,
    CATEGORY_PARTS,
    DIMENSIONS,
    PART_NAMES,
    ToolGeometry,
    ToolRequest,
    all_dimension_names,
    build_tool,
    draw_dims,
    farthest_point_sampling,
    generate_tool,
)
from schemas.params.tools import ToolsParams

PARAMS = ToolsParams()
PER_CATEGORY = 4  # docs/design.md 5.1 default
SEEDS = (11, 12, 13, 14)
H = 1e-4  # normal probe offset (m)
ARM = 0.004  # peeler arm cross-section, as in physics/tools.py (_ARM)
OVERLAP = 0.0005  # part overlap, as in physics/tools.py (_OVERLAP)
assert tools_mod._ARM == ARM and tools_mod._OVERLAP == OVERLAP  # keep the derivations below honest


def ranges(category: str) -> dict[str, tuple[float, float]]:
    return getattr(PARAMS, category).model_dump()


def request(category: str, seed: int, **kw) -> ToolRequest:
    args = dict(
        category=category,
        ranges=ranges(category),
        density=getattr(PARAMS.density, category),
        grasp_fraction=PARAMS.grasp_fraction,
        n_points=PARAMS.points,
        n_dense=PARAMS.dense_samples,
        rng=np.random.default_rng(seed),
    )
    args.update(kw)
    return ToolRequest(**args)


@pytest.fixture(scope="module")
def tools() -> list[ToolGeometry]:
    return [generate_tool(request(c, s)) for c in CATEGORIES for s in SEEDS[:PER_CATEGORY]]


def tool_mesh(t: ToolGeometry) -> trimesh.Trimesh:
    return trimesh.Trimesh(t.vertices, t.faces, process=False)


def ulp32(x: float) -> float:
    """One float32 ulp at |x|: twice the worst rounding of a float64 coordinate to float32."""
    return float(np.spacing(np.float32(abs(x)))) + 1e-15


def assert_f32_close(measured: float, expected: float, what: str) -> None:
    assert abs(measured - expected) <= ulp32(expected), f"{what}: {measured!r} vs {expected!r}"


# ---------------------------------------------------------------------------------------------
# Independent float64 geometry helpers
# ---------------------------------------------------------------------------------------------


def closest_on_triangles(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Exact float64 distance from each point (P, 3) to the nearest of the triangles (F, 3, 3).

    Ericson's region test, vectorized over (P, F). Open3D's RaycastingScene distance is float32 and
    is off by up to ~1e-5 m on the crayon body's long sliver triangles (barycentric cancellation),
    so it cannot certify |distance| < 1e-6; this reference can.
    """
    p = p[:, None, :]
    a, b, c = tri[None, :, 0], tri[None, :, 1], tri[None, :, 2]
    ab, ac, ap, bp, cp = b - a, c - a, p - a, p - b, p - c

    def dot(u, v):
        return np.einsum("...k,...k->...", u, v)

    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        inside = a + ab * (vb / denom)[..., None] + ac * (vc / denom)[..., None]
        t_ab = (d1 / (d1 - d3))[..., None]
        t_ac = (d2 / (d2 - d6))[..., None]
        t_bc = ((d4 - d3) / ((d4 - d3) + (d5 - d6)))[..., None]
    q = inside
    q = np.where(((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0))[..., None], b + (c - b) * t_bc, q)
    q = np.where(((vb <= 0) & (d2 >= 0) & (d6 <= 0))[..., None], a + ac * t_ac, q)
    q = np.where(((vc <= 0) & (d1 >= 0) & (d3 <= 0))[..., None], a + ab * t_ab, q)
    q = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, q)
    q = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, q)
    q = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, q)
    return np.linalg.norm(p - q, axis=-1).min(axis=1)


def polyhedron_mass_properties(v: np.ndarray, f: np.ndarray, density: float):
    """Volume, centre of mass and inertia about it, by signed tetrahedra against the origin."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    volume = det.sum() / 6.0
    com = (det[:, None] * (a + b + c)).sum(0) / 24.0 / volume
    canon = np.array([[2.0, 1.0, 1.0], [1.0, 2.0, 1.0], [1.0, 1.0, 2.0]])
    A = np.stack([a, b, c], axis=-1)  # (F, 3, 3), columns a, b, c
    second = (det[:, None, None] * A @ canon @ A.transpose(0, 2, 1)).sum(0) / 120.0  # ∫ x x^T dV
    cov = density * (second - volume * np.outer(com, com))
    return volume, com, np.trace(cov) * np.eye(3) - cov


def sharp_edge_explains(mesh: trimesh.Trimesh, p: np.ndarray, h: float) -> bool:
    """Whether a failed ±h·n probe at p is explained by a sharp mesh edge next to p.

    At an edge whose interior (convex) or exterior (concave) angle θ is below 90° — adjacent face
    normals with n1·n2 < 0 — a probe from a point within h·cot θ of the edge leaves its own face's
    half-space through the neighbouring face. That is geometry, not a wrong normal. Only the peeler
    has such edges (arm against handle bottom / blade, arm tip wedge: θ = 90° − arm_spread).
    """
    n = mesh.face_normals[mesh.face_adjacency]
    d = np.einsum("ij,ij->i", n[:, 0], n[:, 1])
    sharp = d < -1e-9
    if not sharp.any():
        return False
    cos_t = -d[sharp]
    cot_t = cos_t / np.sqrt(1.0 - cos_t**2)
    e = mesh.vertices[mesh.face_adjacency_edges[sharp]]  # (E, 2, 3)
    u = e[:, 1] - e[:, 0]
    s = np.clip(np.einsum("ij,ij->i", p - e[:, 0], u) / np.einsum("ij,ij->i", u, u), 0.0, 1.0)
    dist = np.linalg.norm(p - (e[:, 0] + s[:, None] * u), axis=1)
    return bool(np.any(dist <= h * cot_t * 1.01 + 1e-9))


def expected_layout(t: ToolGeometry) -> dict:
    """Hand-derived extents, handle z-range and grasp half gap for the default ranges.

    Default ranges guarantee the orderings used here (scraper blade wider than the handle, handle
    thicker than the blade, blade taller than edge + 4 mm; crayon tip inside the body radius; peeler
    arms reaching past the handle radius); test_default_ranges_orderings checks them.
    """
    d = t.dims
    if t.category == "scraper":
        bw, bh, bt, hw, ht, hl = (
            d[k]
            for k in (
                "blade_width",
                "blade_height",
                "blade_thickness",
                "handle_width",
                "handle_thickness",
                "handle_length",
            )
        )
        return dict(
            x=bw / 2,
            y=ht / 2,
            z=bh + hl,
            handle=(bh, bh + hl),
            gap=ht / 2,
            handle_x=hw / 2,
            handle_y=ht / 2,
            bottom_y=bt / 6,
            bottom_x=bw / 2,
        )
    if t.category == "crayon":
        r, tl, bl = d["radius"], d["tip_length"], d["body_length"]
        rr, off = d["tip_radius_ratio"] * r, d["tip_offset_ratio"] * r
        return dict(
            x=r,
            y=r,
            z=tl + bl,
            handle=(tl, tl + bl),
            gap=r,
            handle_x=r,
            handle_y=r,
            bottom_y=rr,
            bottom_x=(off - rr, off + rr),
        )
    a = np.deg2rad(d["arm_spread"])
    hr, hl, al, bh, bt = (
        d[k] for k in ("handle_radius", "handle_length", "arm_length", "blade_height", "blade_thickness")
    )
    z_root = bh / 2 + al * np.cos(a)
    return dict(
        x=al * np.sin(a) + ARM,
        y=hr,
        z=z_root + hl,
        handle=(z_root, z_root + hl),
        gap=hr,
        handle_x=hr,
        handle_y=hr,
        bottom_y=bt / 2,
        bottom_x=al * np.sin(a) + ARM,
        arm_top=z_root + ARM,
    )


# ---------------------------------------------------------------------------------------------
# Mesh and hulls
# ---------------------------------------------------------------------------------------------


def test_shapes_and_dtypes(tools):
    assert [t.category for t in tools] == [c for c in CATEGORIES for _ in range(PER_CATEGORY)]
    for t in tools:
        n = PARAMS.points
        assert t.points.shape == (n, 3) and t.normals.shape == (n, 3) and t.part.shape == (n,)
        assert t.points.dtype == t.normals.dtype == np.float64 and t.part.dtype == np.int64
        assert t.vertices.dtype == np.float64 and t.faces.dtype == np.int64
        assert t.com.shape == (3,) and t.inertia.shape == (3, 3) and t.grasp_pose.shape == (7,)
        assert set(t.dims) == set(DIMENSIONS[t.category])


def test_mesh_is_closed_consistent_solid(tools):
    for t in tools:
        m = tool_mesh(t)
        assert m.is_watertight and m.is_winding_consistent, t.dims
        assert m.volume > 0, t.dims
        assert t.faces.min() >= 0 and t.faces.max() < len(t.vertices)
        assert np.all(m.area_faces > 0), "degenerate triangles in the union mesh"


def test_hulls_are_solid_parts_of_the_category(tools):
    for t in tools:
        assert {h.part for h in t.hulls} == set(CATEGORY_PARTS[t.category])
        vols = [trimesh.convex.convex_hull(h.vertices).volume for h in t.hulls]
        assert all(v > 0 for v in vols), vols
        # the mesh is the union of the hulls: at least the biggest part, at most their sum
        vol = tool_mesh(t).volume
        assert max(vols) < vol <= sum(vols) * (1 + 1e-6)


def test_mesh_vertices_lie_on_the_union_of_hulls(tools):
    """Every union vertex is on some hull's boundary and strictly inside none (float32 rounding)."""
    from scipy.spatial import ConvexHull

    for t in tools:
        tol = ulp32(np.abs(t.vertices).max())
        sd = np.stack(
            [
                (t.vertices @ eq[:, :3].T + eq[:, 3]).max(1)
                for eq in (ConvexHull(h.vertices).equations for h in t.hulls)
            ],
            axis=1,
        )
        assert np.all(sd.min(1) <= tol), "mesh vertex outside every hull"
        assert np.all(sd.min(1) >= -tol), "mesh vertex strictly inside a hull (not on the union's surface)"


def test_scraper_union_volume_matches_closed_form(tools):
    for t in (t for t in tools if t.category == "scraper"):
        d = t.dims
        bw, bh, bt, eh = d["blade_width"], d["blade_height"], d["blade_thickness"], d["edge_height"]
        hw, ht, hl = d["handle_width"], d["handle_thickness"], d["handle_length"]
        zc = eh - OVERLAP  # below: the bevelled edge alone; above: the blade box covers the edge
        edge = bw * (bt / 3 * zc + (2 * bt / 3) / eh * zc**2 / 2)
        blade = bw * bt * (bh - zc)
        handle = hw * ht * (hl + 0.004) - min(hw, bw) * min(ht, bt) * 0.004  # minus its overlap with the blade
        expected = edge + blade + handle
        assert tool_mesh(t).volume == pytest.approx(expected, rel=1e-6)


def test_crayon_union_volume_matches_closed_form(tools):
    n = 32
    for t in (t for t in tools if t.category == "crayon"):
        d = t.dims
        r, tl, bl = d["radius"], d["tip_length"], d["body_length"]
        area = lambda rho: n / 2 * rho**2 * np.sin(2 * np.pi / n)  # noqa: E731 (regular 32-gon)
        rho0 = d["tip_radius_ratio"] * r
        zc = tl - OVERLAP  # the body starts here; the tip's slice above it lies inside the body
        rhoc = rho0 + (r - rho0) * zc / tl  # (tip offset + tip radius < r over the whole slice)
        a0, ac = area(rho0), area(rhoc)
        tip_below = zc / 3 * (a0 + ac + np.sqrt(a0 * ac))  # oblique frustum of homothetic polygons
        expected = tip_below + area(r) * (bl + OVERLAP)
        assert tool_mesh(t).volume == pytest.approx(expected, rel=1e-6)


# ---------------------------------------------------------------------------------------------
# Surface points, normals, labels
# ---------------------------------------------------------------------------------------------


def test_points_lie_on_the_surface(tools):
    for t in tools:
        tri = t.vertices[t.faces]
        dist = closest_on_triangles(t.points, tri)
        assert dist.max() < 1e-9, dist.max()  # sampled as barycentric combinations: exact up to rounding
        assert np.unique(t.points, axis=0).shape[0] == len(t.points)


def test_normals_are_unit_and_outward(tools):
    for t in tools:
        np.testing.assert_allclose(np.linalg.norm(t.normals, axis=1), 1.0, atol=1e-12)
        m = tool_mesh(t)
        sdf = EnvironmentSDF(m, nsamples=3)  # 3-ray vote on the sign; only the sign matters here
        out = sdf.signed_distance(t.points + H * t.normals)
        inn = sdf.signed_distance(t.points - H * t.normals)
        bad = np.flatnonzero((out <= 0) | (inn >= 0))
        # Tolerance: only points next to an acute edge (see sharp_edge_explains) may fail, and only
        # the peeler has such edges; scraper and crayon must pass for every point.
        if t.category != "peeler":
            assert bad.size == 0, (t.category, t.points[bad], t.normals[bad])
        unexplained = [i for i in bad if not sharp_edge_explains(m, t.points[i], H)]
        assert not unexplained, (t.category, t.points[unexplained], t.normals[unexplained])
        assert bad.size <= 0.01 * len(t.points)


def test_normals_match_the_face_the_point_lies_on(tools):
    """Stronger than the sign probe: n is the unit normal of a mesh face containing p."""
    for t in tools:
        m = tool_mesh(t)
        tri = t.vertices[t.faces]
        # candidate faces: those with normal == n; p must be on one of them
        for p, n in zip(t.points[::8], t.normals[::8], strict=True):
            cand = np.flatnonzero(np.all(np.abs(m.face_normals - n) < 1e-12, axis=1))
            assert cand.size, n
            assert closest_on_triangles(p[None], tri[cand])[0] < 1e-9


def test_labels_cover_exactly_the_category_parts(tools):
    for t in tools:
        labels = {PART_NAMES[i] for i in np.unique(t.part)}
        assert labels == set(CATEGORY_PARTS[t.category]), (t.category, labels)
        assert t.part.min() >= 0 and t.part.max() < len(PART_NAMES)


def test_each_point_lies_on_a_hull_of_its_label(tools):
    for t in tools:
        hull_tri = {}
        for h in t.hulls:
            hm = trimesh.convex.convex_hull(h.vertices)
            hull_tri.setdefault(h.part, []).append(hm.vertices[hm.faces])
        tol = 2 * ulp32(np.abs(t.vertices).max())  # points live on the float32-rounded union mesh
        for part, tris in hull_tri.items():
            sel = t.part == PART_NAMES.index(part)
            dist = closest_on_triangles(t.points[sel], np.concatenate(tris))
            assert dist.max() <= tol, (t.category, part, dist.max())


# ---------------------------------------------------------------------------------------------
# Dimensions and measured geometry
# ---------------------------------------------------------------------------------------------


def test_default_ranges_orderings():
    """The orderings expected_layout relies on hold over the whole default ranges."""
    s, c, p = PARAMS.scraper, PARAMS.crayon, PARAMS.peeler
    assert s.blade_width[0] > s.handle_width[1] and s.handle_thickness[0] > s.blade_thickness[1]
    assert s.blade_height[0] > s.edge_height[1] + 0.004
    assert c.tip_radius_ratio[1] + c.tip_offset_ratio[1] < 1.0
    assert p.arm_length[0] * np.sin(np.deg2rad(p.arm_spread[0])) + ARM > p.handle_radius[1]
    assert p.handle_radius[0] > max(ARM / 2, p.blade_thickness[1] / 2)


def test_dims_within_ranges(tools):
    for t in tools:
        for name, (lo, hi) in ranges(t.category).items():
            assert lo <= t.dims[name] <= hi, (t.category, name, t.dims[name])


def test_draw_dims_order_bounds_and_degenerate_range():
    rng = np.random.default_rng(0)
    for c in CATEGORIES:
        dims = draw_dims(c, ranges(c), rng)
        assert tuple(dims) == DIMENSIONS[c]
        pinned = {k: (lo, lo) for k, (lo, _) in ranges(c).items()}
        assert draw_dims(c, pinned, rng) == {k: lo for k, (lo, _) in pinned.items()}
    # uniform: many draws fill the range
    draws = np.array([draw_dims("crayon", ranges("crayon"), rng)["radius"] for _ in range(2000)])
    lo, hi = PARAMS.crayon.radius
    assert lo <= draws.min() < lo + 0.01 * (hi - lo) and hi - 0.01 * (hi - lo) < draws.max() < hi
    assert abs(draws.mean() - (lo + hi) / 2) < 0.02 * (hi - lo)


def test_all_dimension_names():
    names = all_dimension_names()
    assert len(names) == len(set(names))
    assert set(names) == {n for c in CATEGORIES for n in DIMENSIONS[c]}
    assert names[: len(DIMENSIONS["scraper"])] == DIMENSIONS["scraper"]


def test_measured_extents_match_dims(tools):
    for t in tools:
        e = expected_layout(t)
        lo, hi = t.vertices.min(0), t.vertices.max(0)
        for axis, key in ((0, "x"), (1, "y")):
            assert_f32_close(hi[axis], e[key], f"{t.category} +{key}")
            assert_f32_close(lo[axis], -e[key], f"{t.category} -{key}")
        assert_f32_close(lo[2], 0.0, f"{t.category} working end at z=0")
        assert_f32_close(hi[2], e["z"], f"{t.category} total length")


def test_scraper_blade_width_is_the_x_extent(tools):
    for t in (t for t in tools if t.category == "scraper"):
        width = np.ptp(t.vertices[:, 0])
        assert abs(width - t.dims["blade_width"]) <= 2 * ulp32(t.dims["blade_width"] / 2)


def test_handle_cross_section_matches_dims(tools):
    """Above the handle's low end only the handle (crayon: body) remains; its x/y half extents."""
    for t in tools:
        e = expected_layout(t)
        z0 = e.get("arm_top", e["handle"][0]) + 1e-6
        v = t.vertices[t.vertices[:, 2] > z0]
        assert_f32_close(np.abs(v[:, 0]).max(), e["handle_x"], f"{t.category} handle x")
        assert_f32_close(np.abs(v[:, 1]).max(), e["handle_y"], f"{t.category} handle y")
        if t.category != "scraper":  # round handles: every vertex on the radius
            rad = np.hypot(v[:, 0], v[:, 1])
            assert np.all(np.abs(rad - e["handle_x"]) <= 2 * ulp32(e["handle_x"]))


def test_working_end_cross_section(tools):
    """z = 0 face: scraper edge a third of the blade thick; crayon flat tip off-axis; peeler blade."""
    for t in tools:
        e = expected_layout(t)
        v = t.vertices[np.abs(t.vertices[:, 2]) <= 1e-9]
        assert len(v) >= 3
        assert_f32_close(np.abs(v[:, 1]).max(), e["bottom_y"], f"{t.category} bottom y")
        if t.category == "crayon":
            assert_f32_close(v[:, 0].min(), e["bottom_x"][0], "crayon tip x min")
            assert_f32_close(v[:, 0].max(), e["bottom_x"][1], "crayon tip x max")
        else:
            assert_f32_close(np.abs(v[:, 0]).max(), e["bottom_x"], f"{t.category} bottom x")


@pytest.mark.xfail(
    strict=True,
    reason="trimesh's manifold boolean hands the vertices to manifold3d as float32, so the union mesh "
    "is float32-quantized (up to ~7e-9 m off the float64 hulls) although stored as float64",
)
def test_mesh_is_float64_exact(tools):
    """The comparison float64 vertices would allow (blade half width to 1e-12 m)."""
    t = next(t for t in tools if t.category == "scraper")
    assert abs(t.vertices[:, 0].max() - t.dims["blade_width"] / 2) <= 1e-12


# ---------------------------------------------------------------------------------------------
# Mass properties
# ---------------------------------------------------------------------------------------------


def test_mass_is_density_times_volume(tools):
    for t in tools:
        rho = getattr(PARAMS.density, t.category)
        vol, com, inertia = polyhedron_mass_properties(t.vertices, t.faces, rho)
        assert vol == pytest.approx(tool_mesh(t).volume, rel=1e-12)
        assert t.mass == pytest.approx(rho * vol, rel=1e-9)
        np.testing.assert_allclose(t.com, com, rtol=0, atol=1e-12)
        np.testing.assert_allclose(t.inertia, inertia, rtol=1e-9, atol=1e-9 * np.abs(inertia).max())


def test_inertia_is_a_valid_rigid_body_tensor(tools):
    for t in tools:
        assert np.array_equal(t.inertia, t.inertia.T)
        ev = np.linalg.eigvalsh(t.inertia)
        assert ev.min() > 0, ev
        i1, i2, i3 = np.sort(ev)
        assert i1 + i2 >= i3 * (1 - 1e-12), ev  # triangle inequality of principal moments
        # long along z: smallest moment about the tool axis
        assert np.argmin(np.diag(t.inertia)) == 2


def test_com_inside_bounds_and_on_symmetry_planes(tools):
    for t in tools:
        lo, hi = t.vertices.min(0), t.vertices.max(0)
        assert np.all(lo < t.com) and np.all(t.com < hi)
        tol_xy = 1e-9
        assert abs(t.com[1]) < tol_xy  # every tool is mirror-symmetric in y
        assert abs(t.inertia[0, 1]) < 1e-9 * t.inertia[0, 0] and abs(t.inertia[1, 2]) < 1e-9 * t.inertia[0, 0]
        if t.category == "crayon":
            # the worn tip sits towards +x (offset > 0): the asymmetry shows in the com
            assert t.com[0] > 0 if t.dims["tip_offset_ratio"] > 1e-3 else abs(t.com[0]) < tol_xy
        else:
            assert abs(t.com[0]) < tol_xy  # scraper and peeler are mirror-symmetric in x too
            assert abs(t.inertia[0, 2]) < 1e-9 * t.inertia[0, 0]
        assert EnvironmentSDF(tool_mesh(t), nsamples=3).signed_distance(t.com[None])[0] < 0


def test_centred_crayon_is_axisymmetric():
    d = draw_dims("crayon", ranges("crayon"), np.random.default_rng(5))
    d["tip_offset_ratio"] = 0.0
    t = build_tool(
        "crayon", d, density=1000.0, grasp_fraction=0.5, n_points=64, n_dense=2048, rng=np.random.default_rng(0)
    )
    # a regular 32-gon's second moment is isotropic: Ixx == Iyy, no products, com on the axis
    assert t.inertia[0, 0] == pytest.approx(t.inertia[1, 1], rel=1e-6)
    assert np.abs(t.com[:2]).max() < 1e-9


# ---------------------------------------------------------------------------------------------
# Grasp
# ---------------------------------------------------------------------------------------------


def test_grasp_pose_on_the_handle_axis(tools):
    for t in tools:
        e = expected_layout(t)
        lo, hi = e["handle"]
        gz = lo + PARAMS.grasp_fraction * (hi - lo)
        np.testing.assert_allclose(t.grasp_pose, [0.0, 0.0, gz, 0.0, 0.0, 0.0, 1.0], rtol=0, atol=1e-15)
        assert lo < t.grasp_pose[2] < hi
        assert t.grasp_half_gap == pytest.approx(e["gap"], rel=1e-15)


def test_grasp_pads_touch_the_handle_at_half_gap(tools):
    """Along y through the grasp point the surface is at ±grasp_half_gap: inside within, outside beyond."""
    for t in tools:
        g, z = t.grasp_half_gap, t.grasp_pose[2]
        contact = np.array([[0.0, g, z], [0.0, -g, z]])
        assert closest_on_triangles(contact, t.vertices[t.faces]).max() <= 2 * ulp32(max(g, z))
        sdf = EnvironmentSDF(tool_mesh(t), nsamples=3)
        assert sdf.signed_distance(t.grasp_pose[None, :3])[0] < -0.9 * g
        probe = np.array([[0.0, s * (g + k * H), z] for s in (-1.0, 1.0) for k in (-1.0, 1.0)])
        s = sdf.signed_distance(probe)
        assert s[0] < 0 and s[1] > 0 and s[2] < 0 and s[3] > 0, s  # ±(g-H) inside, ±(g+H) outside


# ---------------------------------------------------------------------------------------------
# Farthest point sampling
# ---------------------------------------------------------------------------------------------


def naive_fps(points: np.ndarray, count: int) -> np.ndarray:
    chosen = [0]
    for _ in range(1, count):
        d = np.array([min(np.linalg.norm(p - points[j]) for j in chosen) for p in points])
        chosen.append(int(np.argmax(d)))
    return np.array(chosen)


def min_pairwise(points: np.ndarray) -> float:
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    return float(d[np.triu_indices(len(points), 1)].min())


def test_fps_matches_naive_reference():
    pts = np.random.default_rng(3).normal(size=(120, 3))
    idx = farthest_point_sampling(pts, 25)
    assert idx.dtype == np.int64 and idx[0] == 0
    np.testing.assert_array_equal(idx, naive_fps(pts, 25))


def test_fps_unique_spread_and_gonzalez_invariant():
    rng = np.random.default_rng(4)
    pts = rng.random((3000, 3))
    k = 64
    idx = farthest_point_sampling(pts, k)
    assert idx[0] == 0 and len(np.unique(idx)) == k
    sel = pts[idx]
    random_sel = pts[rng.choice(len(pts), k, replace=False)]
    assert min_pairwise(sel) >= min_pairwise(random_sel)
    # greedy (Gonzalez) invariant: the covering radius of the cloud never exceeds the chosen set's
    # minimum pairwise distance, and the successive pick distances are non-increasing
    cover = np.sqrt(((pts[:, None] - sel[None]) ** 2).sum(-1)).min(1)
    assert cover.max() <= min_pairwise(sel) + 1e-12
    picks = [np.linalg.norm(sel[:j] - sel[j], axis=1).min() for j in range(1, k)]
    assert np.all(np.diff(picks) <= 1e-12)


def test_tool_points_are_fps_spread(tools):
    """The tool's 256 points beat a random 256 of a dense surface sample at spacing."""
    rng = np.random.default_rng(9)
    for t in tools[::PER_CATEGORY]:
        dense, _ = trimesh.sample.sample_surface(tool_mesh(t), PARAMS.dense_samples, seed=rng)
        random_sel = np.asarray(dense)[rng.choice(len(dense), len(t.points), replace=False)]
        assert min_pairwise(t.points) > min_pairwise(random_sel)


# ---------------------------------------------------------------------------------------------
# Determinism, requests, errors
# ---------------------------------------------------------------------------------------------


def assert_tools_identical(a: ToolGeometry, b: ToolGeometry) -> None:
    assert a.category == b.category and a.dims == b.dims
    for f in ("vertices", "faces", "points", "normals", "part", "com", "inertia", "grasp_pose"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert a.mass == b.mass and a.grasp_half_gap == b.grasp_half_gap
    assert len(a.hulls) == len(b.hulls)
    for ha, hb in zip(a.hulls, b.hulls, strict=True):
        assert ha.part == hb.part and np.array_equal(ha.vertices, hb.vertices)


def test_same_seed_same_tool_different_seed_different_dims(tools):
    for i, c in enumerate(CATEGORIES):
        again = generate_tool(request(c, SEEDS[0]))
        assert_tools_identical(tools[i * PER_CATEGORY], again)
        other = generate_tool(request(c, SEEDS[0] + 1000))
        assert all(other.dims[k] != again.dims[k] for k in DIMENSIONS[c])
        assert not np.array_equal(other.points, again.points)


def test_generate_tool_is_draw_then_build_on_one_stream():
    req = request("peeler", 21)
    rng = np.random.default_rng(21)
    dims = draw_dims("peeler", ranges("peeler"), rng)
    built = build_tool(
        "peeler",
        dims,
        density=req.density,
        grasp_fraction=req.grasp_fraction,
        n_points=req.n_points,
        n_dense=req.n_dense,
        rng=rng,
    )
    assert_tools_identical(generate_tool(req), built)


def test_request_pickles_and_regenerates_identically():
    req = request("scraper", 31)
    copy = pickle.loads(pickle.dumps(req))
    assert_tools_identical(generate_tool(req), generate_tool(copy))


def test_unknown_category_is_rejected():
    with pytest.raises(ValueError, match="unknown tool category"):
        build_tool(
            "spatula", {}, density=1.0, grasp_fraction=0.5, n_points=16, n_dense=64, rng=np.random.default_rng(0)
        )


# ---------------------------------------------------------------------------------------------
# Property: any dims inside the default ranges
# ---------------------------------------------------------------------------------------------


@st.composite
def category_and_dims(draw):
    c = draw(st.sampled_from(CATEGORIES))
    dims = {k: draw(st.floats(lo, hi, allow_nan=False)) for k, (lo, hi) in ranges(c).items()}
    return c, dims


@settings(max_examples=24, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(category_and_dims(), st.integers(0, 2**32 - 1))
def test_property_any_default_dims_give_a_closed_tool_with_all_parts(cd, seed):
    c, dims = cd
    t = build_tool(
        c, dims, density=1000.0, grasp_fraction=0.6, n_points=128, n_dense=2048, rng=np.random.default_rng(seed)
    )
    m = tool_mesh(t)
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    assert {PART_NAMES[i] for i in np.unique(t.part)} == set(CATEGORY_PARTS[c])
    e = expected_layout(t)
    assert_f32_close(t.vertices[:, 2].max(), e["z"], f"{c} total length")
    assert t.mass == pytest.approx(1000.0 * m.volume, rel=1e-12)
